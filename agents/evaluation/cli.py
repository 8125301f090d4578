"""``python -m agents.evaluation.cli``: scripted-walk occupancy evaluation (thin over :func:`run_scripted_eval`).

Examples:
    python -m agents.evaluation.cli --agents random forward_turn frontier --episodes 3 --steps 500
    python -m agents.evaluation.cli --agents frontier ppo:runs/ppo/policy.pt --mapper gpocc \\
        --mapper-checkpoint assets/checkpoints/gpocc_pp_rgbd.pt --video-episodes 1 --output-dir outputs/eval_gpocc

    python -m agents.evaluation.cli --merge outputs/eval_a outputs/eval_b --output-dir outputs/eval

``--merge`` joins evaluations of the same episodes for different agents (for example run in parallel
processes, one torch thread each) into one report. Writes ``report.md`` (Markdown tables), ``coverage.png`` (coverage and IoU against steps, one curve
per agent), ``results.json`` and, with ``--video-episodes N``, GIFs of the first N episodes of each agent.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

from agents.evaluation.report import write_outputs
from agents.evaluation.runner import (
    EvalResults,
    PolicyEvalConfig,
    merge_results,
    resolve_agents,
    run_scripted_eval,
)
from agents.sb3 import TRUST_PICKLE_HELP
from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.core.config_flags import add_config_flags, config_from_flags

# Old flag names that differ from the PolicyEvalConfig field they set (deprecated, one release).
DEPRECATED_FLAGS: dict[str, str] = {"--deterministic": "deterministic_policies", "--videos": "video_episodes"}


def add_eval_arguments(p: argparse.ArgumentParser, output_dir: str) -> None:
    """The evaluation options shared by this CLI and ``python -m agents.sb3.evaluate``: one flag per
    :class:`PolicyEvalConfig` field, and ``--debug``."""
    add_config_flags(
        p,
        PolicyEvalConfig,
        defaults={"output_dir": output_dir},
        aliases=DEPRECATED_FLAGS,
        help_overrides={"trust_pickle": TRUST_PICKLE_HELP},
    )
    add_debug_flag(p)


def eval_config_from_args(args: argparse.Namespace) -> PolicyEvalConfig:
    """The :class:`PolicyEvalConfig` of options added by :func:`add_eval_arguments`."""
    return config_from_flags(PolicyEvalConfig, args, [f.name for f in dataclasses.fields(PolicyEvalConfig)])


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
    p.add_argument(
        "--merge",
        nargs="+",
        default=None,
        metavar="DIR",
        help="instead of running: join the results.json of these output folders (same episodes, other "
        "agents) into one report in --output-dir",
    )
    p.add_argument(
        "--paired-against",
        default=None,
        metavar="AGENT",
        help="also tabulate every other agent minus this one, episode by episode (same scene and start)",
    )
    add_eval_arguments(p, output_dir="outputs/eval")
    return p


def publish_results(
    results: EvalResults, output_dir: str | None = None, paired_against: str | None = None
) -> None:
    """Write the table, plot, JSON and videos of ``results`` and print the table and the paths."""
    paths = write_outputs(results, output_dir, paired_against)
    print(paths["report"].read_text(encoding="utf-8"))  # the table as written, not built a second time
    print("wrote " + ", ".join(str(p) for p in paths.values()))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    parser = build_parser()
    args = parser.parse_args(argv)

    def run() -> None:
        if args.merge:
            parts = []
            for folder in args.merge:
                path = Path(folder) / "results.json"
                if not path.is_file():
                    raise FileNotFoundError(f"--merge: no results.json in {folder}")
                parts.append(EvalResults.load_json(path))
            publish_results(merge_results(parts), args.output_dir, args.paired_against)
            return
        config = eval_config_from_args(args)
        if args.paired_against is not None:  # checked before the episodes run, not after
            names = list(resolve_agents(args.agents, config.deterministic_policies, config.trust_pickle))
            if args.paired_against not in names:
                raise ValueError(f"--paired-against {args.paired_against!r} is not one of the agents {names}")
        publish_results(run_scripted_eval(args.agents, config), paired_against=args.paired_against)

    return run_cli(run, parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
