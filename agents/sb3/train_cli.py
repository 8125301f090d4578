"""``python -m agents.sb3.train_cli``: train an SB3 exploration policy (thin over :func:`train_policy`).

Examples:
    python -m agents.sb3.train_cli --total-timesteps 30000 --n-envs 2 --output-dir runs/ppo
    python -m agents.sb3.train_cli --reward both --algo A2C --output-dir runs/a2c
    python -m agents.sb3.train_cli --resume runs/ppo/policy.pt --total-timesteps 10000 --output-dir runs/ppo
    python -m agents.sb3.train_cli --config my_run.json      # a PolicyTrainConfig as JSON (unknown keys are errors)
"""

from __future__ import annotations

import os

# NumPy's OpenBLAS reads this when it loads: with one worker the env steps in this process, and its
# small matrix products run faster on one thread than on spin-waiting ones (agents/env_factory.py).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import logging
from dataclasses import fields, replace
from pathlib import Path

from agents.env_factory import EnvSpec, ScenePoolSpec
from agents.sb3 import TRUST_PICKLE_HELP
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.train import train_policy
from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.core.config_flags import add_config_flags, flag_values

# Fields of PolicyTrainConfig without a generated flag: ``env`` has one flag per EnvSpec field instead, and
# the scene pools have the count shortcuts ``--train-scenes`` / ``--eval-scenes``.
_HAND_WRITTEN: tuple[str, ...] = ("env", "train_scenes", "eval_scenes")
DEPRECATED_FLAGS: dict[str, str] = {"--episode-steps": "max_episode_steps"}  # EnvSpec's field


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m agents.sb3.train_cli",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="PolicyTrainConfig JSON; the flags below override it")
    train = p.add_argument_group("training (PolicyTrainConfig fields; a flag overrides --config)")
    add_config_flags(
        train,
        PolicyTrainConfig,
        exclude=_HAND_WRITTEN,
        overrides_only=True,
        help_overrides={"trust_pickle": TRUST_PICKLE_HELP},
    )
    train.add_argument("--train-scenes", type=int, help="number of train-split scenes (indices 0..n-1)")
    train.add_argument("--eval-scenes", type=int, help="number of val-split scenes for EvalCallback")
    env = p.add_argument_group("env (EnvSpec fields; a flag overrides --config)")
    add_config_flags(env, EnvSpec, overrides_only=True, aliases=DEPRECATED_FLAGS)
    add_debug_flag(p)
    return p


def _config_file(path: Path) -> PolicyTrainConfig:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--config {path}: cannot read it as JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"--config {path}: expected a JSON object, got {type(data).__name__}")
    return PolicyTrainConfig.from_dict(data)


def config_from_args(args: argparse.Namespace) -> PolicyTrainConfig:
    """The :class:`PolicyTrainConfig` of ``--config`` (or the defaults) with the flags given applied."""
    base = _config_file(args.config) if args.config else PolicyTrainConfig()
    changes = flag_values(PolicyTrainConfig, args, [n for n in TRAIN_FIELDS if n not in _HAND_WRITTEN])
    env = flag_values(EnvSpec, args, ENV_FIELDS)
    if env:
        changes["env"] = replace(base.env, **env)
    if args.train_scenes is not None:
        changes["train_scenes"] = ScenePoolSpec(split="train", count=args.train_scenes)
    if args.eval_scenes is not None:
        changes["eval_scenes"] = ScenePoolSpec(split="val", count=args.eval_scenes)
    return replace(base, **changes)


TRAIN_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(PolicyTrainConfig))
ENV_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EnvSpec))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)

    def run() -> None:
        result = train_policy(config_from_args(args))
        print(
            f"saved {result.policy_path} (and {result.model_path.name}) after {result.timesteps} steps "
            f"({result.trained_steps} here, {result.seconds:.0f} s, {result.steps_per_s:.1f} env steps/s)"
        )

    return run_cli(run, parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
