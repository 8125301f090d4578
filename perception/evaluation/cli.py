"""``python -m perception.evaluation.cli``: both protocols, baselines and ablations; Markdown + JSON.

Example::

    python -m perception.evaluation.cli --data-dir /work/gpocc_data/val --out-dir benchmarks/results/perception_eval \
        --checkpoint gpocc_pp=assets/checkpoints/gpocc_pp.pt --checkpoint gpocc=assets/checkpoints/gpocc.pt
    # the paper's EmbodiedOcc-ScanNet val scenes (imported once into our format)
    python -m perception.evaluation.cli --data-dir /data/scene_occ --data-format embodiedocc --phase val \
        --out-dir runs/eval_eo --checkpoint gpocc_pp=assets/checkpoints/gpocc_pp.pt
    # one report from evaluations run in parallel processes (same data and settings)
    python -m perception.evaluation.cli --merge OUT_DIR RUN_DIR_1 RUN_DIR_2 ...
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.core.config_flags import add_config_flags, config_from_flags, warn_deprecated_flag
from perception.data.paper import add_data_format_flags, resolve_data_dir
from perception.evaluation.methods import DepthBackprojectionMethod, OracleMethod
from perception.evaluation.report import merge_results, write_report
from perception.evaluation.run import (
    CARVING_SUFFIX,
    EMBODIED_RULES,
    NO_PRUNING_NAME,
    ROLE_NAMES,
    WITH_PRUNING_NAME,
    OccupancyEvalConfig,
    evaluate,
)


def parse_rule(text: str) -> float | str:
    """``--embodied-occupancy-threshold``: 'checkpoint', 'argmax' or a number."""
    if text in EMBODIED_RULES:
        return text
    try:
        return float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected one of {EMBODIED_RULES} or a number in (0, 1), got {text!r}"
        ) from exc


# OccupancyEvalConfig fields whose flag is hand-written: ROLE=PATH pairs, and a number or a rule name.
_HAND_WRITTEN: tuple[str, ...] = ("checkpoints", "embodied_occupancy_threshold")
# Old flag names that differ from the OccupancyEvalConfig field they set (deprecated, one release).
DEPRECATED_FLAGS: dict[str, str | tuple[str, bool]] = {
    "--data": "data_dir",
    "--out": "out_dir",
    "--no-pruning-of": "pruning_ablation_of",  # its name before shipped checkpoints could be unpruned
    "--no-pruning-only": ("pruning_ablation_only", True),
}


class _AppendCheckpoint(argparse._AppendAction):
    """``--checkpoints ROLE=PATH`` (repeated); its old name ``--checkpoint`` logs a deprecation warning."""

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string == "--checkpoint":
            warn_deprecated_flag(parser.prog, option_string, "--checkpoints")
        super().__call__(parser, namespace, values, option_string)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m perception.evaluation.cli", description=__doc__.split("\n")[0]
    )
    add_config_flags(p, OccupancyEvalConfig, exclude=_HAND_WRITTEN, aliases=DEPRECATED_FLAGS)
    add_data_format_flags(p, phase="val")
    p.add_argument(
        "--checkpoints",
        "--checkpoint",  # its old name: deprecated, one release
        action=_AppendCheckpoint,
        required=True,
        metavar="ROLE=PATH",
        help=f"a model to evaluate; ROLE is one of {sorted(ROLE_NAMES)} (repeat the option)",
    )
    p.add_argument(
        "--embodied-occupancy-threshold",
        type=parse_rule,
        default="checkpoint",
        metavar="TAU",
        help="embodied protocol: a voxel is occupied when 1 - p_empty > TAU; 'argmax' (the paper) or "
        "'checkpoint' (default: each checkpoint's calibrated rule, argmax where it has none)",
    )
    add_debug_flag(p)
    args = p.parse_args(argv)
    args.parser = p
    return args


def merge_main(argv: list[str]) -> int:
    """``--merge OUT DIR1 DIR2 ...``: one report from the results.json of runs done in parallel."""
    p = argparse.ArgumentParser(prog="python -m perception.evaluation.cli --merge")
    p.add_argument("out", help="output folder of the merged report")
    p.add_argument("dirs", nargs="+", help="run folders, each with a results.json")
    add_debug_flag(p)
    args = p.parse_args(argv)
    return run_cli(lambda: _merge(args.out, args.dirs), p, args.debug)


def _merge(out: str, dirs: list[str]) -> None:
    parts = [json.loads(Path(d, "results.json").read_text()) for d in dirs]
    order = [
        OracleMethod.name,
        *ROLE_NAMES.values(),
        *(name + CARVING_SUFFIX for name in ROLE_NAMES.values()),
        NO_PRUNING_NAME,
        WITH_PRUNING_NAME,
        DepthBackprojectionMethod.name,
    ]
    _, md = write_report(merge_results(parts, order), out)
    print(md.read_text())


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--merge":
        return merge_main(argv[1:])
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    pairs = []
    for spec in args.checkpoints:
        role, sep, path = spec.partition("=")
        if not sep:
            args.parser.error(f"--checkpoint expects ROLE=PATH, got {spec!r}")
        pairs.append((role, path))
    return run_cli(lambda: _evaluate(args, pairs), args.parser, args.debug)


def _evaluate(args: argparse.Namespace, pairs: list[tuple[str, str]]) -> None:
    args.data_dir = resolve_data_dir(args.data_dir, args.data_format, args.phase, args.converted_data)
    roles = [r for r, _ in pairs]
    pruning_ablation = (
        None
        if args.pruning_ablation_of.lower() == "none" or args.pruning_ablation_of not in roles
        else args.pruning_ablation_of
    )
    config = config_from_flags(
        OccupancyEvalConfig,
        args,
        [f.name for f in dataclasses.fields(OccupancyEvalConfig) if f.name not in _HAND_WRITTEN],
        data_dir=args.data_dir,
        pruning_ablation_of=pruning_ablation,
        checkpoints=tuple(pairs),
        embodied_occupancy_threshold=args.embodied_occupancy_threshold,
    )
    evaluate(config)
    print(config.out_dir.rstrip("/") + "/results.md")
    print(Path(config.out_dir, "results.md").read_text())


if __name__ == "__main__":
    raise SystemExit(main())
