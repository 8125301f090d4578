"""``python -m perception.evaluation.cli``: both protocols, baselines and ablations; Markdown + JSON.

Example::

    python -m perception.evaluation.cli --data /work/gpocc_data/val --out benchmarks/results/perception_eval \
        --checkpoint gpocc_pp=assets/checkpoints/gpocc_pp.pt --checkpoint gpocc=assets/checkpoints/gpocc.pt
    # the paper's EmbodiedOcc-ScanNet val scenes (imported once into our format)
    python -m perception.evaluation.cli --data /data/scene_occ --data-format embodiedocc --phase val \
        --out runs/eval_eo --checkpoint gpocc_pp=assets/checkpoints/gpocc_pp.pt
    # one report from evaluations run in parallel processes (same data and settings)
    python -m perception.evaluation.cli --merge OUT_DIR RUN_DIR_1 RUN_DIR_2 ...
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from gpocc_env.core.cli import add_debug_flag, run_cli
from perception.data.paper import add_data_format_flags, resolve_data_dir
from perception.evaluation.methods import DepthBackprojectionMethod, OracleMethod
from perception.evaluation.report import merge_results, write_report
from perception.evaluation.run import (
    CARVING_SUFFIX,
    EMBODIED_RULES,
    NO_PRUNING_NAME,
    ROLE_NAMES,
    WITH_PRUNING_NAME,
    EvalConfig,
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


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m perception.evaluation.cli", description=__doc__.split("\n")[0]
    )
    p.add_argument("--data", required=True, help="evaluation data set folder (e.g. the val split)")
    p.add_argument("--out", required=True, help="output folder (results.md, results.json)")
    add_data_format_flags(p, phase="val")
    p.add_argument(
        "--checkpoint",
        action="append",
        required=True,
        metavar="ROLE=PATH",
        help=f"a model to evaluate; ROLE is one of {sorted(ROLE_NAMES)} (repeat the option)",
    )
    p.add_argument(
        "--main", default="gpocc_pp", help="role of the model the depth back-projection baseline uses"
    )
    p.add_argument(
        "--pruning-ablation-of",
        "--no-pruning-of",  # its name before shipped checkpoints could be unpruned
        dest="pruning_ablation_of",
        default="gpocc",
        help="role re-evaluated at the other opacity-pruning setting: without pruning if its checkpoint "
        "prunes, else with the paper's 0.01 ('none' = skip)",
    )
    p.add_argument(
        "--pruning-ablation-only",
        "--no-pruning-only",
        dest="pruning_ablation_only",
        action="store_true",
        help="score only the pruning-ablation row",
    )
    p.add_argument(
        "--carving-of", default=None, help="role re-evaluated with the mapper's free-space carving on"
    )
    p.add_argument(
        "--embodied-occupancy-threshold",
        type=parse_rule,
        default="checkpoint",
        metavar="TAU",
        help="embodied protocol: a voxel is occupied when 1 - p_empty > TAU; 'argmax' (the paper) or "
        "'checkpoint' (default: each checkpoint's calibrated rule, argmax where it has none)",
    )
    p.add_argument("--no-baselines", action="store_true", help="skip the oracle and depth back-projection")
    p.add_argument("--frame-stride", type=int, default=1, help="monocular protocol: every N-th frame")
    p.add_argument("--max-sequences", type=int, default=None)
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")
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
    for spec in args.checkpoint:
        role, sep, path = spec.partition("=")
        if not sep:
            args.parser.error(f"--checkpoint expects ROLE=PATH, got {spec!r}")
        pairs.append((role, path))
    return run_cli(lambda: _evaluate(args, pairs), args.parser, args.debug)


def _evaluate(args: argparse.Namespace, pairs: list[tuple[str, str]]) -> None:
    args.data = resolve_data_dir(args.data, args.data_format, args.phase, args.converted_data)
    roles = [r for r, _ in pairs]
    pruning_ablation = (
        None
        if args.pruning_ablation_of.lower() == "none" or args.pruning_ablation_of not in roles
        else args.pruning_ablation_of
    )
    config = EvalConfig(
        data_dir=args.data,
        out_dir=args.out,
        checkpoints=tuple(pairs),
        main=args.main,
        pruning_ablation_of=pruning_ablation,
        pruning_ablation_only=args.pruning_ablation_only,
        carving_of=args.carving_of,
        embodied_occupancy_threshold=args.embodied_occupancy_threshold,
        baselines=not args.no_baselines,
        frame_stride=args.frame_stride,
        max_sequences=args.max_sequences,
        device=args.device,
        threads=args.threads,
        progress=not args.no_progress,
    )
    evaluate(config)
    print(config.out_dir.rstrip("/") + "/results.md")
    print(Path(config.out_dir, "results.md").read_text())


if __name__ == "__main__":
    raise SystemExit(main())
