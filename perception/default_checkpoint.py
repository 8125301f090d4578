"""The checkpoint ``mapper="gpocc"`` runs when none is given: the one place that names it.

Apart from :mod:`perception.checkpoints` so that the CLIs and configs that show or take this default
(``agents/env_factory.py``, ``agents/evaluation/cli.py``) do not import torch.
"""

from __future__ import annotations

from pathlib import Path

from assets import asset_path

# GPOcc++ on the rendered depth: the best for an agent that has the env's depth (README, "Measured figures")
DEFAULT_CHECKPOINT_ASSET: tuple[str, str] = ("checkpoints", "gpocc_pp_rgbd.pt")
DEFAULT_CHECKPOINT: str = "assets/" + "/".join(
    DEFAULT_CHECKPOINT_ASSET
)  # as written in a repository checkout


def default_checkpoint() -> Path:
    """The bundled default checkpoint's path (found from an editable install and from a wheel alike)."""
    return asset_path(*DEFAULT_CHECKPOINT_ASSET)
