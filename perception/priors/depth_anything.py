"""Depth-Anything-V2 as the geometry prior, through ``transformers`` (optional extra ``depth-anything``).

The paper uses DepthAnything-V2 on nuScenes (Implementation Details). Here the model is loaded
from a local checkpoint folder (``DepthAnythingForDepthEstimation.save_pretrained`` layout: no
network access at run time). Its DPT neck's highest-resolution fused map is F, resized to 1/4 of
the input and projected to C channels to give F^(1/4); the range is regressed by this package's own
MLP_depth (sec:ray, ``d = MLP_depth(F^(1/4))``), because Depth-Anything's head predicts relative
inverse depth, not range. All weights stay trainable (end-to-end adaptation, sec:loss).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch.nn.functional as F
from torch import Tensor, nn

from perception.priors.base import DepthHead, GeometryPrior, PriorOutput


def _import_depth_anything():
    try:
        from transformers import DepthAnythingForDepthEstimation
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            "The Depth-Anything prior needs `transformers`: pip install 'gpocc-env[depth-anything]'"
        ) from exc
    return DepthAnythingForDepthEstimation


class DepthAnythingPrior(GeometryPrior):
    """Depth-Anything(-V2) backbone + DPT neck from a local checkpoint, then a 1 x 1 projection and MLP_depth.

    Args:
        path: Local folder holding ``config.json`` and the weights of a ``DepthAnythingForDepthEstimation``.
        out_channels: C, channels of F^(1/4).
        d_max: Range bound of the depth head, metres.
    """

    def __init__(self, path: str | Path, out_channels: int, d_max: float) -> None:
        super().__init__()
        path = Path(path)
        if not (path / "config.json").is_file():
            raise FileNotFoundError(
                f"DepthAnythingPrior: {path} is not a Depth-Anything checkpoint folder (no config.json); "
                "save one with DepthAnythingForDepthEstimation.save_pretrained(path)"
            )
        cls = _import_depth_anything()
        self.model = cls.from_pretrained(str(path), local_files_only=True)
        self.patch_size = int(self.model.config.patch_size)
        self.out_channels = int(out_channels)
        self.project = nn.Conv2d(self.model.config.fusion_hidden_size, out_channels, 1)
        self.depth_head = DepthHead(out_channels, d_max)

    def forward(
        self,
        images: Tensor,  # [B, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, 3, 3] pixels (unused)
        depth: Tensor | None = None,  # [B, H, W] ignored
    ) -> PriorOutput:
        self.check_images(images, "DepthAnythingPrior")
        h, w = images.shape[-2:]
        # The ViT needs a multiple of the patch size; round up so no image content is lost.
        hp, wp = math.ceil(h / self.patch_size), math.ceil(w / self.patch_size)
        x = self.normalize_images(images)
        if (hp * self.patch_size, wp * self.patch_size) != (h, w):
            x = F.interpolate(
                x, size=(hp * self.patch_size, wp * self.patch_size), mode="bilinear", align_corners=False
            )
        feature_maps = self.model.backbone.forward_with_filtered_kwargs(x).feature_maps
        fused = self.model.neck(feature_maps, hp, wp)[-1]  # [B, fusion_hidden, ~8 hp, ~8 wp]
        f4 = self.project(F.interpolate(fused, size=(h // 4, w // 4), mode="bilinear", align_corners=False))
        d = self.depth_head(f4)
        return PriorOutput(
            features=fused,
            features_quarter=f4,
            depth=d,
            depth_valid=d.new_ones(d.shape).bool(),
            predicted_depth=d,
        )
