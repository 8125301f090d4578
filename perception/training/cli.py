"""``python -m perception.training.cli``: train GPOcc / GPOcc++ on a built data set.

Examples::

    # GPOcc++ with the two-stage schedule (monocular, then temporal with cached history features)
    python -m perception.training.cli --data /work/gpocc_data/train --out runs/gpocc_pp \
        --preset gpocc_pp --monocular-steps 600 --temporal-steps 300
    # the same, after 2000 steps of the built-in prior alone on the depth loss (stage 0)
    python -m perception.training.cli --data /work/gpocc_data/train --out runs/gpocc_pp \
        --preset gpocc_pp --prior-steps 2000 --monocular-steps 600 --temporal-steps 300
    # GPOcc++ from a trained GPOcc: the fusion and the offsets start as identities (the shipped recipe)
    python -m perception.training.cli --data /work/gpocc_data/train --out runs/gpocc_pp \
        --preset gpocc_pp --init runs/gpocc/model.pt --monocular-steps 300 --temporal-steps 700
    # the same on 2 processes (gloo on CPU, nccl on GPUs)
    torchrun --nproc_per_node 2 -m perception.training.cli --data ... --out ... --preset gpocc_pp
    # resume after an interruption: run the same command again (``--no-resume`` starts over)
    # on the paper's EmbodiedOcc-ScanNet (or Occ-ScanNet) folder, imported once into our format
    python -m perception.training.cli --data /data/scene_occ --data-format embodiedocc --out runs/eo --preset gpocc_pp
"""

from __future__ import annotations

import argparse
import json
import logging

from gpocc_env.core.cli import add_debug_flag, json_object_arg, run_cli
from perception.data.paper import add_data_format_flags, resolve_data_dir
from perception.losses import LossConfig
from perception.models import PRESETS
from perception.training.config import TrainConfig
from perception.training.loop import train


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    d = TrainConfig(data_dir=".", out_dir=".")
    p = argparse.ArgumentParser(prog="python -m perception.training.cli", description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="training data set folder (perception.data manifest)")
    p.add_argument("--out", required=True, help="run folder (train_state.pt, model.pt, tb/)")
    add_data_format_flags(p, phase="train")
    p.add_argument("--preset", default=d.preset, choices=PRESETS)
    p.add_argument(
        "--model", default=None, help="JSON object of GPOccConfig overrides, e.g. '{\"num_anchors\": 8}'"
    )
    p.add_argument(
        "--init",
        default=None,
        help="initial weights: a model checkpoint (a finished stage 1; or a GPOcc for a GPOcc++, whose fusion "
        "and offsets then start as identities)",
    )
    p.add_argument(
        "--prior-steps", type=int, default=d.prior_steps, help="stage 0: the prior alone on the depth loss"
    )
    p.add_argument("--prior-batch-size", type=int, default=d.prior_batch_size, help="frames per stage-0 step")
    p.add_argument("--prior-lr", type=float, default=None, help="peak lr of stage 0 (default: --lr)")
    p.add_argument(
        "--freeze-prior",
        action="store_true",
        help="keep the geometry prior fixed in the occupancy stages (start from a stage-0 run with --init)",
    )
    p.add_argument(
        "--prior-lr-scale",
        type=float,
        default=d.prior_lr_scale,
        help="the prior's lr in the occupancy stages as a fraction of --lr (default 1: one rate)",
    )
    p.add_argument("--monocular-steps", type=int, default=d.monocular_steps)
    p.add_argument("--temporal-steps", type=int, default=d.temporal_steps)
    p.add_argument("--clip-length", type=int, default=d.clip_length)
    p.add_argument("--batch-size", type=int, default=d.batch_size, help="items per process and step")
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--warmup", type=int, default=d.warmup_steps)
    p.add_argument("--weight-decay", type=float, default=d.weight_decay)
    p.add_argument("--grad-clip", type=float, default=d.grad_clip)
    p.add_argument(
        "--loss", default=None, help="JSON object of LossConfig fields, e.g. '{\"depth_weight\": 0.5}'"
    )
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    p.add_argument("--log-every", type=int, default=d.log_every)
    p.add_argument("--device", default=d.device, choices=["auto", "cpu", "cuda"])
    p.add_argument(
        "--threads", type=int, default=d.num_threads, help="torch threads per process (0 = default)"
    )
    p.add_argument("--no-resume", action="store_true", help="ignore an existing train_state.pt")
    p.add_argument("--no-progress", action="store_true")
    add_debug_flag(p)
    args = p.parse_args(argv)
    args.model = json_object_arg(p, "--model", args.model)
    args.loss = json_object_arg(p, "--loss", args.loss)
    args.parser = p
    return args


def _json(value: str | dict | None) -> dict | None:
    """A flag's JSON object: already parsed by :func:`parse_args`, or the text of one."""
    return json.loads(value) if isinstance(value, str) and value else (value or None)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    return TrainConfig(
        data_dir=args.data,
        out_dir=args.out,
        preset=args.preset,
        model_overrides=_json(args.model),
        init_checkpoint=args.init,
        prior_steps=args.prior_steps,
        prior_batch_size=args.prior_batch_size,
        prior_lr=args.prior_lr,
        freeze_prior=args.freeze_prior,
        prior_lr_scale=args.prior_lr_scale,
        monocular_steps=args.monocular_steps,
        temporal_steps=args.temporal_steps,
        clip_length=args.clip_length,
        batch_size=args.batch_size,
        lr=args.lr,
        warmup_steps=args.warmup,
        weight_decay=args.weight_decay,
        grad_clip=args.grad_clip,
        loss=LossConfig.from_dict(_json(args.loss)) if args.loss else LossConfig(),
        seed=args.seed,
        checkpoint_every=args.checkpoint_every,
        log_every=args.log_every,
        device=args.device,
        num_threads=args.threads,
        resume=not args.no_resume,
        progress=not args.no_progress,
    )


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = parse_args(argv)

    def run() -> None:
        args.data = resolve_data_dir(args.data, args.data_format, args.phase, args.converted_data)
        path = train(config_from_args(args))
        print(f"model checkpoint: {path}")

    return run_cli(run, args.parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
