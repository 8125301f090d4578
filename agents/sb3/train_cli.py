"""``python -m agents.sb3.train_cli``: train an SB3 exploration policy (thin over :func:`train_policy`).

Examples:
    python -m agents.sb3.train_cli --total-timesteps 30000 --n-envs 2 --output-dir runs/ppo
    python -m agents.sb3.train_cli --reward both --algo A2C --output-dir runs/a2c
    python -m agents.sb3.train_cli --resume runs/ppo/policy.pt --total-timesteps 10000 --output-dir runs/ppo
    python -m agents.sb3.train_cli --config my_run.json      # a TrainConfig as JSON (unknown keys are errors)
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import replace
from pathlib import Path

from agents.env_factory import REWARD_PRESETS, ScenePoolSpec
from agents.sb3 import TRUST_PICKLE_HELP
from agents.sb3.config import TrainConfig
from agents.sb3.train import train_policy
from gpocc_env.core.cli import add_debug_flag, json_object_arg, run_cli


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m agents.sb3.train_cli",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="TrainConfig JSON; the flags below override it")
    p.add_argument("--algo", help="SB3 algorithm name (default PPO)")
    p.add_argument("--total-timesteps", type=int)
    p.add_argument("--time-limit-s", type=float, help="stop and save after this many seconds")
    p.add_argument("--n-envs", type=int)
    p.add_argument("--vec-env", choices=["subproc", "dummy"])
    p.add_argument("--seed", type=int)
    p.add_argument("--output-dir")
    p.add_argument(
        "--resume",
        help="a saved policy to continue training: policy.pt (weights only) or, with --trust-pickle, an SB3 .zip",
    )
    p.add_argument("--trust-pickle", action="store_true", help=TRUST_PICKLE_HELP)
    p.add_argument("--reward", choices=list(REWARD_PRESETS))
    p.add_argument("--image-size", type=int)
    p.add_argument("--episode-steps", type=int, help="training episode length")
    p.add_argument("--train-scenes", type=int, help="number of train-split scenes (indices 0..n-1)")
    p.add_argument("--eval-scenes", type=int, help="number of val-split scenes for EvalCallback")
    p.add_argument("--eval-freq", type=int)
    p.add_argument("--checkpoint-freq", type=int)
    p.add_argument("--algo-kwargs", help="JSON object, e.g. '{\"n_steps\": 128}'")
    p.add_argument("--progress-bar", action="store_true")
    add_debug_flag(p)
    return p


def _config_file(path: Path) -> TrainConfig:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--config {path}: cannot read it as JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"--config {path}: expected a JSON object, got {type(data).__name__}")
    return TrainConfig.from_dict(data)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of the parsed flags (``args.algo_kwargs``: a dict, None, or its JSON text)."""
    base = _config_file(args.config) if args.config else TrainConfig()
    algo_kwargs = args.algo_kwargs
    if isinstance(algo_kwargs, str):
        algo_kwargs = json.loads(algo_kwargs)
    top = {
        "algo": args.algo,
        "total_timesteps": args.total_timesteps,
        "time_limit_s": args.time_limit_s,
        "n_envs": args.n_envs,
        "vec_env": args.vec_env,
        "seed": args.seed,
        "output_dir": args.output_dir,
        "resume": args.resume,
        "eval_freq": args.eval_freq,
        "checkpoint_freq": args.checkpoint_freq,
        "algo_kwargs": algo_kwargs,
    }
    changes = {k: v for k, v in top.items() if v is not None}
    if args.progress_bar:
        changes["progress_bar"] = True
    if args.trust_pickle:
        changes["trust_pickle"] = True
    env = {"reward": args.reward, "image_size": args.image_size, "max_episode_steps": args.episode_steps}
    env = {k: v for k, v in env.items() if v is not None}
    if env:
        changes["env"] = replace(base.env, **env)
    if args.train_scenes is not None:
        changes["train_scenes"] = ScenePoolSpec(split="train", count=args.train_scenes)
    if args.eval_scenes is not None:
        changes["eval_scenes"] = ScenePoolSpec(split="val", count=args.eval_scenes)
    return replace(base, **changes)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)
    args.algo_kwargs = json_object_arg(parser, "--algo-kwargs", args.algo_kwargs)

    def run() -> None:
        result = train_policy(config_from_args(args))
        print(
            f"saved {result.policy_path} (and {result.model_path.name}) after {result.timesteps} steps "
            f"({result.trained_steps} here, {result.seconds:.0f} s, {result.steps_per_s:.1f} env steps/s)"
        )

    return run_cli(run, parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
