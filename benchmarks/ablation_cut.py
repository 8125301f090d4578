"""Cut a trained GPOcc++ checkpoint to the paper's ablation models (GPOcc, K = 1), as a start for training them.

The weights without the fusion and offset modules (and, for K = 1, with one anchor per ray):
:func:`perception.models.ablation.cut_to_ablation`. The cut carries no mapper rule; calibrate one
for the trained model. Usage::

    .venv/bin/python benchmarks/ablation_cut.py assets/checkpoints/gpocc_pp_rgbd.pt runs/abl_gpocc_init.pt --ablation gpocc
    .venv/bin/python benchmarks/ablation_cut.py assets/checkpoints/gpocc_pp_rgbd.pt runs/abl_k1_init.pt --ablation gpocc_no_ray_sampling
"""

from __future__ import annotations

import argparse
import logging

from perception.checkpoints import load_checkpoint, save_checkpoint
from perception.models.ablation import ABLATIONS, cut_to_ablation

logger = logging.getLogger("ablation_cut")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", help="a GPOcc++ checkpoint")
    parser.add_argument("out", help="where the cut checkpoint goes")
    parser.add_argument("--ablation", choices=ABLATIONS, required=True)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    cut = cut_to_ablation(load_checkpoint(args.source).model, args.ablation)
    save_checkpoint(
        args.out, cut, extra={"lineage": f"{args.source} cut to {args.ablation} (ablation_cut.py)"}
    )
    logger.info("wrote %s: %s, %d parameters", args.out, args.ablation, cut.num_parameters()["total"])


if __name__ == "__main__":
    main()
