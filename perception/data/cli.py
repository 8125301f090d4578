"""``python -m perception.data.cli``: build a data set of posed frames and ground truth from the env.

Example::

    python -m perception.data.cli --split train --num-scenes 200 --out data/train --workers 2
    python -m perception.data.cli --split train --num-scenes 200 --out data/train --resume  # finish / check
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import time

from gpocc_env.core.cli import add_debug_flag, run_cli
from perception.data.build import build_dataset
from perception.data.config import FOREIGN_SPLIT, DatasetConfig
from perception.data.randomize import DomainRandomization


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    d = DatasetConfig(split="train", num_scenes=1, out_dir=".")
    p = argparse.ArgumentParser(prog="python -m perception.data.cli", description=__doc__.split("\n")[0])
    p.add_argument("--split", required=True, choices=["train", "val", "test", FOREIGN_SPLIT])
    p.add_argument("--num-scenes", type=int, required=True, help="sequences (one per scene) to build")
    p.add_argument("--out", required=True, help="output folder (shards + manifest.json)")
    p.add_argument("--first-scene", type=int, default=d.first_scene)
    p.add_argument("--frames", type=int, default=d.frames_per_sequence, help="frames per sequence")
    p.add_argument("--image-size", type=int, default=d.image_size)
    p.add_argument("--hfov", type=float, default=d.hfov_deg)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--shard-size", type=int, default=d.sequences_per_shard, help="sequences per shard")
    p.add_argument("--workers", type=int, default=d.workers, help="worker processes (0 = in this process)")
    p.add_argument("--frames-between", type=int, default=d.frames_between, help="walk steps between frames")
    p.add_argument(
        "--randomize",
        nargs="?",
        const="{}",
        default=None,
        metavar="JSON",
        help="domain randomisation of every sequence (perception.data.randomize.DomainRandomization); "
        "optional JSON of its fields, e.g. '{\"hfov_deg\": [70, 90]}'",
    )
    p.add_argument(
        "--resume", action="store_true", help="keep valid shards of an earlier build, build the rest"
    )
    p.add_argument("--no-progress", action="store_true")
    add_debug_flag(p)
    args = p.parse_args(argv)
    args.parser = p
    return args


def _exit_on_sigterm(signum: int, frame: object) -> None:
    # SystemExit unwinds through build_dataset: the pool is terminated and the bar closed.
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        return run_cli(lambda: _build(args), args.parser, args.debug)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _randomization(text: str | None) -> DomainRandomization | None:
    if text is None:
        return None
    try:
        values = json.loads(text)
    except ValueError as err:
        raise ValueError(
            f"--randomize: not JSON ({err}); pass e.g. '{{}}' or '{{\"hfov_deg\": [70, 90]}}'"
        ) from err
    if not isinstance(values, dict):
        raise ValueError(f"--randomize: expected a JSON object of DomainRandomization fields, got {text!r}")
    return DomainRandomization.from_dict(values)


def _build(args: argparse.Namespace) -> None:
    config = DatasetConfig(
        split=args.split,
        num_scenes=args.num_scenes,
        out_dir=args.out,
        first_scene=args.first_scene,
        frames_per_sequence=args.frames,
        image_size=args.image_size,
        hfov_deg=args.hfov,
        seed=args.seed,
        sequences_per_shard=args.shard_size,
        workers=args.workers,
        frames_between=args.frames_between,
        randomize=_randomization(args.randomize),
    )
    t0 = time.perf_counter()
    path = build_dataset(config, resume=args.resume, progress=not args.no_progress)
    print(
        f"wrote {path} ({config.num_scenes} sequences x {config.frames_per_sequence} frames) in {time.perf_counter() - t0:.1f} s"
    )


if __name__ == "__main__":
    raise SystemExit(main())
