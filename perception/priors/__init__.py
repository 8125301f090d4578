"""Geometry priors (the paper's GP, sec:ray): built-in CNN, its monocular depth network, Depth-Anything-V2, sensor depth."""

from __future__ import annotations

from typing import TYPE_CHECKING

from perception.priors.base import DepthHead, GeometryPrior, PriorOutput
from perception.priors.builtin import BuiltinPrior
from perception.priors.mono_depth import MonoDepthNet, MonoDepthPrior
from perception.priors.sensor_depth import SensorDepthPrior, downsample_depth_to_range

__all__ = [
    "BuiltinPrior",
    "DepthHead",
    "GeometryPrior",
    "MonoDepthNet",
    "MonoDepthPrior",
    "PriorOutput",
    "SensorDepthPrior",
    "build_prior",
    "downsample_depth_to_range",
]


if TYPE_CHECKING:  # the models package imports this one; no runtime import back
    from perception.models.config import GPOccConfig


def build_prior(config: GPOccConfig) -> GeometryPrior:
    """The prior a :class:`~perception.models.config.GPOccConfig` names."""
    if config.prior == "builtin":
        return BuiltinPrior(config.backbone_widths, config.feature_dim, config.d_max)
    if config.prior == "sensor_depth":
        return SensorDepthPrior(
            config.backbone_widths, config.feature_dim, config.d_max, config.sensor_depth_reduce
        )
    if config.prior == "mono_depth":
        return MonoDepthPrior(
            config.backbone_widths,
            config.feature_dim,
            config.d_max,
            config.mono_depth_widths,
            config.mono_depth_downsample,
            config.mono_depth_floor_contact,
        )
    if config.prior == "depth_anything":
        from perception.priors.depth_anything import DepthAnythingPrior  # optional extra: import lazily

        return DepthAnythingPrior(config.depth_anything_path, config.feature_dim, config.d_max)
    raise ValueError(f"build_prior: unknown prior {config.prior!r}")
