"""The typed configuration of GPOcc / GPOcc++ and its named presets.

One code base with switches: GPOcc is the model without multi-image fusion and without offsets
(paper sec:gpocc); GPOcc++ adds Ray-Conditioned Multi-Image Fusion (sec:ccmif) and Offset-Guided Ray
Anchoring (sec:oara). The defaults follow the paper's "Implementation Details" (K = 16, tau = 0.01)
and docs/architecture.md §3 "Model defaults" (scale 0.01 + 0.07 * sigmoid), sized so that the whole model runs at
interactive rates on a CPU at 128 x 128.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from gpocc_env.core.classes import CLASS_SETS, ClassSetName, num_classes
from gpocc_env.core.config import StrictConfig, coerce_value, field_types
from perception.gaussians import DEFAULT_PRUNE_TAU
from perception.splatting import SplatConfig

PriorKind = Literal["builtin", "depth_anything", "sensor_depth", "mono_depth"]
FusionMode = Literal["none", "temporal", "multiview"]
DepthReduce = Literal["min", "median"]
PresetName = Literal["gpocc", "gpocc_fusion", "gpocc_pp", "gpocc_no_ray_sampling"]

PRESETS: tuple[str, ...] = ("gpocc", "gpocc_fusion", "gpocc_pp", "gpocc_no_ray_sampling")
_PRIOR_KINDS: tuple[str, ...] = ("builtin", "depth_anything", "sensor_depth", "mono_depth")
_FUSION_MODES: tuple[str, ...] = ("none", "temporal", "multiview")
_DEPTH_REDUCE: tuple[str, ...] = ("min", "median")


@dataclass(frozen=True)
class GPOccConfig(StrictConfig):
    """Every switch and size of the model.

    Attributes:
        prior: Geometry prior (paper's GP): the small built-in backbone trained with the model,
            Depth-Anything-V2 through ``transformers`` (needs ``depth_anything_path``), or the
            built-in backbone whose depth is replaced by sensor depth (RGB-D input), or the built-in
            backbone's features with the range of its own monocular depth network
            (``"mono_depth"``, ``perception/priors/mono_depth.py``: RGB input, the pose's gravity and height).
        depth_anything_path: Local folder of a ``DepthAnythingForDepthEstimation`` checkpoint.
        sensor_depth_reduce: How a 4 x 4 block of valid sensor z-depths becomes one 1/4-resolution
            depth ("median" is robust to edge pixels, "min" keeps the nearest surface).
        mono_depth_widths: Stage widths (1/2 ... 1/32) of the ``"mono_depth"`` prior's depth network.
        mono_depth_downsample: That network sees the image downsampled by this factor (1 or 2; 2 is
            4x cheaper and decodes one stage further, to the same 1/4 grid).
        mono_depth_floor_contact: That network's distance is gated with the floor distance of the
            cells below each cell in its column (``perception/priors/floor_contact.py``; our addition).
        feature_dim: Channels C of F^(1/4), the fused tokens and the anchor queries.
        backbone_widths: Channels of the built-in backbone's stages at 1/2, 1/4, 1/8, 1/16.
        num_anchors: K, anchors per 1/4-resolution ray (sec:ray; 1 = the "without volumetric ray
            sampling" ablation: the surface point only).
        d_max: Bound of the predicted range along the ray, metres (d = d_max * sigmoid).
        ray_extent_max: Bound of the learned ray extent scale(F), metres (scale = bound * sigmoid).
        head_hidden: Hidden width of the MLP heads (MLP_gs, MLP_off, scale()).
        scale_min: Smallest Gaussian standard deviation, metres (0.01).
        scale_range: Added on top by a sigmoid, metres (0.07).
        fusion: "none" (GPOcc), "temporal" (causal mask + key/value cache) or "multiview"
            (synchronised cameras, no mask).
        fusion_blocks: Number of (local, global) attention block pairs.
        fusion_heads: Attention heads.
        fusion_pool: Tokens are F^(1/4) average-pooled by this factor before attention and the fused
            residual is upsampled back (1 = attention on every F^(1/4) token as in the paper; 2 keeps
            the CPU budget: a 128 x 128 image gives 16 x 16 tokens).
        cache_window: Temporal mode: a step attends to itself and the ``cache_window - 1`` steps
            before it; the cache keeps that many steps, so per-frame cost is flat on long episodes.
        offsets: Offset-Guided Ray Anchoring on/off (sec:oara).
        max_offset: Bound of each residual component, metres (max_offset * tanh).
        prune_tau: Opacity pruning threshold at inference (sec:gs2occ, 0.01).
        splat: Gaussian-to-occupancy settings for the per-frame local-grid occupancy.
        geometry_features: Add features of the surface the anchors' depth describes (world
            height, normal, incidence, range; ``perception/models/geometry.py``) to F^(1/4), so that
            the heads see where a surface is and not only how it looks. Our addition, not the
            paper's; meant for the sensor-depth prior (off: the paper's model).
        geometry_hidden: Width of that module's hidden convolutions.
        geometry_backbone: Also add such features (of the measured depth, a second module of the
            same kind) to the backbone's 1/4 stage, before its 1/8 and 1/16 stages: there they
            reach a receptive field the size of a piece of furniture, where the module on F^(1/4)
            sees 9 x 9 cells. Needs the sensor-depth prior. Our addition, not the paper's.
        class_set: The classes the semantic logits cover (``gpocc_env.core.classes``): ``"indoor"``
            (Occ-ScanNet, 11 + empty) or ``"outdoor"`` (SurroundOcc's nuScenes set, 16 + empty).
    """

    prior: PriorKind = "builtin"
    depth_anything_path: str | None = None
    sensor_depth_reduce: DepthReduce = "median"
    mono_depth_widths: tuple[int, int, int, int, int] = (32, 48, 96, 128, 192)
    mono_depth_downsample: int = 1
    mono_depth_floor_contact: bool = False
    feature_dim: int = 64
    backbone_widths: tuple[int, int, int, int] = (24, 48, 96, 128)
    num_anchors: int = 16
    d_max: float = 10.0
    ray_extent_max: float = 1.0
    head_hidden: int = 64
    scale_min: float = 0.01
    scale_range: float = 0.07
    fusion: FusionMode = "none"
    fusion_blocks: int = 2
    fusion_heads: int = 4
    fusion_pool: int = 2
    cache_window: int = 8
    offsets: bool = False
    max_offset: float = 0.2
    prune_tau: float = DEFAULT_PRUNE_TAU
    splat: SplatConfig = field(default_factory=SplatConfig)
    geometry_features: bool = False
    geometry_hidden: int = 32
    geometry_backbone: bool = False
    class_set: ClassSetName = "indoor"

    def __post_init__(self) -> None:
        object.__setattr__(self, "backbone_widths", tuple(int(w) for w in self.backbone_widths))
        object.__setattr__(self, "mono_depth_widths", tuple(int(w) for w in self.mono_depth_widths))
        if self.prior not in _PRIOR_KINDS:
            raise ValueError(f"GPOccConfig.prior must be one of {_PRIOR_KINDS}, got {self.prior!r}")
        if self.fusion not in _FUSION_MODES:
            raise ValueError(f"GPOccConfig.fusion must be one of {_FUSION_MODES}, got {self.fusion!r}")
        if self.sensor_depth_reduce not in _DEPTH_REDUCE:
            raise ValueError(
                f"GPOccConfig.sensor_depth_reduce must be one of {_DEPTH_REDUCE}, got {self.sensor_depth_reduce!r}"
            )
        if self.prior == "depth_anything" and not self.depth_anything_path:
            raise ValueError(
                "GPOccConfig.prior='depth_anything' needs depth_anything_path (a local checkpoint folder)"
            )
        if len(self.backbone_widths) != 4 or min(self.backbone_widths) <= 0:
            raise ValueError(
                f"GPOccConfig.backbone_widths must be 4 positive ints, got {self.backbone_widths}"
            )
        if self.mono_depth_floor_contact and self.prior != "mono_depth":
            raise ValueError(
                f"GPOccConfig.mono_depth_floor_contact needs prior='mono_depth', got prior={self.prior!r}"
            )
        if self.mono_depth_downsample not in (1, 2):
            raise ValueError(
                f"GPOccConfig.mono_depth_downsample must be 1 or 2, got {self.mono_depth_downsample}"
            )
        if len(self.mono_depth_widths) != 5 or min(self.mono_depth_widths) <= 0:
            raise ValueError(
                f"GPOccConfig.mono_depth_widths must be 5 positive ints, got {self.mono_depth_widths}"
            )
        for name in (
            "feature_dim",
            "num_anchors",
            "head_hidden",
            "fusion_blocks",
            "fusion_heads",
            "geometry_hidden",
        ):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"GPOccConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.fusion_pool not in (1, 2, 4):
            raise ValueError(f"GPOccConfig.fusion_pool must be 1, 2 or 4, got {self.fusion_pool}")
        if self.feature_dim % self.fusion_heads != 0:
            raise ValueError(
                f"GPOccConfig.feature_dim ({self.feature_dim}) must be divisible by fusion_heads ({self.fusion_heads})"
            )
        if self.cache_window < 1:
            raise ValueError(f"GPOccConfig.cache_window must be >= 1, got {self.cache_window}")
        for name in ("d_max", "ray_extent_max", "scale_min", "scale_range", "max_offset"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"GPOccConfig.{name} must be positive, got {getattr(self, name)}")
        if not isinstance(self.splat, SplatConfig):
            raise ValueError(f"GPOccConfig.splat must be a SplatConfig, got {type(self.splat).__name__}")
        if not 0.0 <= self.prune_tau < 1.0:
            raise ValueError(f"GPOccConfig.prune_tau must be in [0, 1), got {self.prune_tau}")
        if self.geometry_backbone and self.prior != "sensor_depth":
            raise ValueError(
                "GPOccConfig.geometry_backbone needs prior='sensor_depth' (it reads the measured depth), "
                f"got prior={self.prior!r}"
            )
        if self.class_set not in CLASS_SETS:
            raise ValueError(f"GPOccConfig.class_set must be one of {CLASS_SETS}, got {self.class_set!r}")

    @property
    def uses_fusion(self) -> bool:
        return self.fusion != "none"

    @property
    def num_classes(self) -> int:
        """Output channels of the occupancy, empty included: 12 (indoor) or 17 (outdoor)."""
        return num_classes(self.class_set)

    def replace(self, **changes: Any) -> GPOccConfig:
        """A copy with ``changes`` applied (checked like a new config; unknown names are errors)."""
        unknown = set(changes) - _field_names()
        if unknown:
            raise ValueError(
                f"GPOccConfig.replace: unknown fields {sorted(unknown)}; known: {sorted(_field_names())}"
            )
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain ``dict`` of str / int / float / bool / None / list (safe for ``torch.load(weights_only=True)``)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, SplatConfig):
                v = dataclasses.asdict(v)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


def _field_names() -> set[str]:
    return {f.name for f in dataclasses.fields(GPOccConfig)}


def preset(name: PresetName | str, **overrides: Any) -> GPOccConfig:
    """A named configuration, optionally with fields overridden.

    - ``gpocc``: GPOcc (no fusion, no offsets).
    - ``gpocc_fusion``: GPOcc + temporal Ray-Conditioned Multi-Image Fusion.
    - ``gpocc_pp``: GPOcc++ (temporal fusion + Offset-Guided Ray Anchoring).
    - ``gpocc_no_ray_sampling``: the ablation "without volumetric ray sampling" (K = 1).

    Raises:
        ValueError: for an unknown preset name (the message lists the known ones) or an unknown
            field among ``overrides`` (a nested config may be a mapping, e.g. ``splat={"opacity_geometry": True}``).
    """
    base: dict[str, Any]
    if name == "gpocc":
        base = {}
    elif name == "gpocc_fusion":
        base = {"fusion": "temporal"}
    elif name == "gpocc_pp":
        base = {"fusion": "temporal", "offsets": True}
    elif name == "gpocc_no_ray_sampling":
        base = {"num_anchors": 1}
    else:
        raise ValueError(f"preset: unknown name {name!r}; known presets: {PRESETS}")
    base.update(overrides)
    hints = field_types(GPOccConfig)  # a nested config given as a mapping (JSON overrides): {"splat": {...}}
    return GPOccConfig().replace(**{key: coerce_value(hints.get(key), value) for key, value in base.items()})
