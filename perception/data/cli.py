"""``python -m perception.data.cli``: build a data set of posed frames and ground truth with the env's walker and renderer.

Example::

    python -m perception.data.cli --split train --num-scenes 200 --out-dir data/train --workers 2
    python -m perception.data.cli --split train --num-scenes 200 --out-dir data/train --resume  # finish / check
    # active data: the walks of a trained policy (its run's train_config.json gives the env)
    python -m perception.data.cli --split train --num-scenes 200 --out-dir data/active --walk policy --policy runs/ppo/policy.pt
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import time

from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.core.config_flags import add_config_flags, config_from_flags
from perception.data.build import build_dataset
from perception.data.config import DatasetConfig
from perception.data.randomize import DomainRandomization

# Old flag names that differ from the DatasetConfig field they set (deprecated, one release).
DEPRECATED_FLAGS: dict[str, str] = {
    "--out": "out_dir",
    "--frames": "frames_per_sequence",
    "--hfov": "hfov_deg",
    "--shard-size": "sequences_per_shard",
}
# ``policy_sha256`` is no flag: the build reads it from the policy file (a manifest pins it).
CONFIG_FIELDS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(DatasetConfig) if f.name not in ("randomize", "policy_sha256")
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m perception.data.cli", description=__doc__.split("\n")[0])
    add_config_flags(p, DatasetConfig, only=CONFIG_FIELDS, aliases=DEPRECATED_FLAGS)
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
    config = config_from_flags(DatasetConfig, args, CONFIG_FIELDS, randomize=_randomization(args.randomize))
    t0 = time.perf_counter()
    path = build_dataset(config, resume=args.resume, progress=not args.no_progress)
    print(
        f"wrote {path} ({config.num_scenes} sequences x {config.frames_per_sequence} frames) in {time.perf_counter() - t0:.1f} s"
    )


if __name__ == "__main__":
    raise SystemExit(main())
