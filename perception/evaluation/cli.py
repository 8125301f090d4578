"""``python -m perception.evaluation.cli``: both protocols, baselines and ablations; Markdown + JSON.

Example::

    python -m perception.evaluation.cli --data /work/gpocc_data/val --out benchmarks/results/perception_eval \
        --checkpoint gpocc_pp=assets/checkpoints/gpocc_pp.pt --checkpoint gpocc=assets/checkpoints/gpocc.pt
    # one report from evaluations run in parallel processes (same data and settings)
    python -m perception.evaluation.cli --merge OUT_DIR RUN_DIR_1 RUN_DIR_2 ...
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from perception.evaluation.methods import DepthBackprojectionMethod, OracleMethod
from perception.evaluation.report import merge_results, write_report
from perception.evaluation.run import CARVING_SUFFIX, NO_PRUNING_NAME, ROLE_NAMES, EvalConfig, evaluate


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m perception.evaluation.cli", description=__doc__.split("\n")[0]
    )
    p.add_argument("--data", required=True, help="evaluation data set folder (e.g. the val split)")
    p.add_argument("--out", required=True, help="output folder (results.md, results.json)")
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
        "--no-pruning-of", default="gpocc", help="role re-evaluated without opacity pruning ('none' = skip)"
    )
    p.add_argument("--no-pruning-only", action="store_true", help="score only the no-pruning variant")
    p.add_argument(
        "--carving-of", default=None, help="role re-evaluated with the mapper's free-space carving on"
    )
    p.add_argument(
        "--embodied-occupancy-threshold",
        type=float,
        default=None,
        metavar="TAU",
        help="embodied protocol: a voxel is occupied when 1 - p_empty > TAU (default: the paper's argmax)",
    )
    p.add_argument("--no-baselines", action="store_true", help="skip the oracle and depth back-projection")
    p.add_argument("--frame-stride", type=int, default=1, help="monocular protocol: every N-th frame")
    p.add_argument("--max-sequences", type=int, default=None)
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def merge_main(argv: list[str]) -> None:
    """``--merge OUT DIR1 DIR2 ...``: one report from the results.json of runs done in parallel."""
    out, *dirs = argv
    parts = [json.loads(Path(d, "results.json").read_text()) for d in dirs]
    order = [
        OracleMethod.name,
        *ROLE_NAMES.values(),
        *(name + CARVING_SUFFIX for name in ROLE_NAMES.values()),
        NO_PRUNING_NAME,
        DepthBackprojectionMethod.name,
    ]
    _, md = write_report(merge_results(parts, order), out)
    print(md.read_text())


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--merge":
        merge_main(argv[1:])
        return
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    pairs = []
    for spec in args.checkpoint:
        role, sep, path = spec.partition("=")
        if not sep:
            raise SystemExit(f"--checkpoint expects ROLE=PATH, got {spec!r}")
        pairs.append((role, path))
    roles = [r for r, _ in pairs]
    no_pruning = (
        None
        if args.no_pruning_of.lower() == "none" or args.no_pruning_of not in roles
        else args.no_pruning_of
    )
    config = EvalConfig(
        data_dir=args.data,
        out_dir=args.out,
        checkpoints=tuple(pairs),
        main=args.main,
        no_pruning_of=no_pruning,
        no_pruning_only=args.no_pruning_only,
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
    main()
