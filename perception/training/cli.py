"""``python -m perception.training.cli``: train GPOcc / GPOcc++ on a built data set.

Examples::

    # GPOcc++ with the two-stage schedule (monocular, then temporal with cached history features)
    python -m perception.training.cli --data-dir /work/gpocc_data/train --out-dir runs/gpocc_pp \
        --preset gpocc_pp --monocular-steps 600 --temporal-steps 300
    # the same, after 2000 steps of the built-in prior alone on the depth loss (stage 0)
    python -m perception.training.cli --data-dir /work/gpocc_data/train --out-dir runs/gpocc_pp \
        --preset gpocc_pp --prior-steps 2000 --monocular-steps 600 --temporal-steps 300
    # 2000 steps of the class logits alone on the rendered class images (4 frames each, no splat) first
    python -m perception.training.cli --data-dir /work/gpocc_data/train --out-dir runs/gpocc_pp \
        --preset gpocc_pp --semantic-steps 2000 --monocular-steps 300 --temporal-steps 200
    # GPOcc++ from a trained GPOcc: the fusion and the offsets start as identities (the shipped recipe)
    python -m perception.training.cli --data-dir /work/gpocc_data/train --out-dir runs/gpocc_pp \
        --preset gpocc_pp --init-checkpoint runs/gpocc/model.pt --monocular-steps 300 --temporal-steps 700
    # the same on 2 processes (gloo on CPU, nccl on GPUs)
    torchrun --nproc_per_node 2 -m perception.training.cli --data-dir ... --out-dir ... --preset gpocc_pp
    # resume after an interruption: run the same command again (``--no-resume`` starts over)
    # on the paper's EmbodiedOcc-ScanNet (or Occ-ScanNet) folder, imported once into our format
    python -m perception.training.cli --data-dir /data/scene_occ --data-format embodiedocc --out-dir runs/eo --preset gpocc_pp
"""

from __future__ import annotations

import argparse
import dataclasses
import logging

from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.core.config_flags import add_config_flags, config_from_flags
from perception.data.paper import add_data_format_flags, resolve_data_dir
from perception.training.config import OccupancyTrainConfig
from perception.training.loop import train

# Old flag names that differ from the OccupancyTrainConfig field they set (deprecated, one release).
DEPRECATED_FLAGS: dict[str, str] = {
    "--data": "data_dir",
    "--out": "out_dir",
    "--model": "model_overrides",
    "--init": "init_checkpoint",
    "--warmup": "warmup_steps",
    "--threads": "num_threads",
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m perception.training.cli", description=__doc__.split("\n")[0])
    add_config_flags(p, OccupancyTrainConfig, aliases=DEPRECATED_FLAGS)
    add_data_format_flags(p, phase="train")
    add_debug_flag(p)
    args = p.parse_args(argv)
    args.parser = p
    return args


def config_from_args(args: argparse.Namespace) -> OccupancyTrainConfig:
    return config_from_flags(OccupancyTrainConfig, args, CONFIG_FIELDS)


CONFIG_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(OccupancyTrainConfig))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)

    def run() -> None:
        args.data_dir = resolve_data_dir(args.data_dir, args.data_format, args.phase, args.converted_data)
        path = train(config_from_args(args))
        print(f"model checkpoint: {path}")

    return run_cli(run, args.parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
