"""``python -m agents.evaluation.cli``: scripted-walk occupancy evaluation (thin over :func:`run_scripted_eval`).

Examples:
    python -m agents.evaluation.cli --agents random forward_turn frontier --episodes 3 --steps 500
    python -m agents.evaluation.cli --agents frontier ppo:runs/ppo/policy.pt --mapper gpocc \\
        --mapper-checkpoint assets/checkpoints/gpocc_pp.pt --videos 1 --output-dir outputs/eval_gpocc

Writes ``report.md`` (Markdown tables), ``coverage.png`` (coverage and IoU against steps, one curve
per agent), ``results.json`` and, with ``--videos N``, GIFs of the first N episodes of each agent.
"""

from __future__ import annotations

import argparse
import logging

from agents.evaluation.report import markdown_report, write_outputs
from agents.evaluation.runner import EvalConfig, EvalResults, run_scripted_eval
from agents.sb3 import TRUST_PICKLE_HELP
from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.mappers.registry import mapper_names
from perception.default_checkpoint import DEFAULT_CHECKPOINT


def add_eval_arguments(p: argparse.ArgumentParser, output_dir: str) -> None:
    """The evaluation options shared by this CLI and ``python -m agents.sb3.evaluate`` (:class:`EvalConfig`)."""
    p.add_argument("--split", default="val", choices=["train", "val", "test"])
    p.add_argument("--scenes", type=int, default=3, help="scenes of the pool")
    p.add_argument("--first-scene", type=int, default=0)
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--mapper", default="oracle", choices=mapper_names())
    p.add_argument("--mapper-checkpoint", help=f"GPOcc++ checkpoint (default {DEFAULT_CHECKPOINT})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--metric-every", type=int, default=50)
    p.add_argument(
        "--deterministic", action="store_true", help="saved policies take their most likely action"
    )
    p.add_argument("--videos", type=int, default=0, help="record the first N episodes of each agent")
    p.add_argument("--output-dir", default=output_dir)
    p.add_argument("--trust-pickle", action="store_true", help=TRUST_PICKLE_HELP)
    add_debug_flag(p)


def eval_config_from_args(args: argparse.Namespace) -> EvalConfig:
    """The :class:`EvalConfig` of options added by :func:`add_eval_arguments`."""
    return EvalConfig(
        split=args.split,
        scenes=args.scenes,
        first_scene=args.first_scene,
        episodes=args.episodes,
        steps=args.steps,
        mapper=args.mapper,
        mapper_checkpoint=args.mapper_checkpoint,
        seed=args.seed,
        image_size=args.image_size,
        metric_every=args.metric_every,
        deterministic_policies=args.deterministic,
        trust_pickle=args.trust_pickle,
        video_episodes=args.videos,
        output_dir=args.output_dir,
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m agents.evaluation.cli",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--agents",
        nargs="+",
        default=["random", "forward_turn", "frontier"],
        help="random, forward_turn, frontier, ppo:<policy.pt> or <label>=<policy.pt> (an SB3 .zip needs "
        "--trust-pickle)",
    )
    add_eval_arguments(p, output_dir="outputs/eval")
    return p


def publish_results(results: EvalResults) -> None:
    """Write the table, plot, JSON and videos of ``results`` and print the table and the paths."""
    paths = write_outputs(results)
    print(markdown_report(results))
    print("wrote " + ", ".join(str(p) for p in paths.values()))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)

    def run() -> None:
        publish_results(run_scripted_eval(args.agents, eval_config_from_args(args)))

    return run_cli(run, parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
