"""``python -m perception.data.paper.cli``: export our data sets in the paper's layouts, or import them.

Examples::

    # our procedural sequences as Occ-ScanNet + EmbodiedOcc-ScanNet (one folder holds both layouts)
    python -m perception.data.paper.cli export --data /work/gpocc_data/val --out /work/paper_data --phase val
    # an EmbodiedOcc-ScanNet folder as one of our data sets (training and evaluation read it)
    python -m perception.data.paper.cli import --data /data/scene_occ --format embodiedocc --phase val --out /work/eo_val
"""

from __future__ import annotations

import argparse
import logging

from gpocc_env.core.cli import add_debug_flag, run_cli
from perception.data.paper.convert import PAPER_FORMATS, export_dataset, import_dataset


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m perception.data.paper.cli", description=__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="command", required=True)
    ex = sub.add_parser("export", help="our data set -> the paper's layouts")
    ex.add_argument("--data", required=True, help="our data set folder (manifest.json)")
    ex.add_argument("--out", required=True, help="output root of the layouts")
    ex.add_argument("--format", default="both", choices=[*PAPER_FORMATS, "both"])
    ex.add_argument("--phase", default="train", help="split name in the layouts' lists (train / val)")
    im = sub.add_parser("import", help="a folder of the paper's layouts -> our data set")
    im.add_argument("--data", required=True, help="the layout's root folder")
    im.add_argument("--out", required=True, help="our data set folder to write (replaced)")
    im.add_argument("--format", default="auto", choices=["auto", *PAPER_FORMATS])
    im.add_argument("--phase", default="train")
    im.add_argument("--frames-per-sequence", type=int, default=None)
    for q in (ex, im):
        q.add_argument("--no-progress", action="store_true")
        add_debug_flag(q)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    def run() -> None:
        if args.command == "export":
            formats = PAPER_FORMATS if args.format == "both" else (args.format,)
            out = export_dataset(args.data, args.out, formats, args.phase, progress=not args.no_progress)
        else:
            out = import_dataset(
                args.data,
                args.out,
                args.format,
                args.phase,
                args.frames_per_sequence,
                progress=not args.no_progress,
            )
        print(f"wrote {out}")

    return run_cli(run, p, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
