"""Configuration of the Gaussian-to-occupancy splatting (paper sec:gs2occ, GaussianFormer-2)."""

from __future__ import annotations

from dataclasses import dataclass

from gpocc_env.core.config import StrictConfig


@dataclass(frozen=True)
class SplatConfig(StrictConfig):
    """How Gaussians are aggregated into voxel occupancy.

    Attributes:
        radius_sigmas: ``m``: each Gaussian touches the voxel cube of radius
            ``ceil(m * max(scale) / voxel)`` around its mean (GaussianFormer-2 uses 3 to 5). Only
            contributions beyond that cube are dropped; at ``m = 3`` a dropped one has ``g < e^-4.5``.
        opacity_geometry: False (default, GaussianFormer-2): geometry ``1 - prod(1 - g_i)`` from the
            Gaussian kernel alone, opacity only weights the semantic mixture. True: geometry uses
            ``a_i * g_i``, so a low-opacity Gaussian also occupies less.
        opacity_gate: False (default). True (our addition, for the paper's pruning at tau,
            sec:gs2occ): geometry uses ``gate(a_i) * g_i`` with the soft step
            ``gate(a) = sigmoid(slope * (logit(a) - logit(tau)))``: ~1 above the pruning threshold,
            ~0 below it, so the geometry is GaussianFormer-2's for the Gaussians the pruning keeps and
            drops the ones it removes, and the occupancy loss holds a needed Gaussian above tau
            without caring how far above. Exclusive with ``opacity_geometry``.
        opacity_gate_tau: The gate's threshold (the paper's pruning tau, 0.01).
        opacity_gate_slope: Its steepness in logit units (1: gate 0.12 at a = tau / 7.4, 0.88 at 7.4 tau).
        max_pairs_per_chunk: Upper bound on (Gaussian, voxel) pairs held at once by the sparse path;
            bounds its memory whatever the number of Gaussians.
        eps: Numerical floor: ``1 - a g`` is clamped to ``>= eps`` before the log, and the semantic
            mixture is ``(sum p c + eps / 11) / (sum p + eps)`` so empty voxels get a uniform (not 0/0)
            distribution and rows always sum to 1.
    """

    radius_sigmas: float = 3.0
    opacity_geometry: bool = False
    opacity_gate: bool = False
    opacity_gate_tau: float = 0.01
    opacity_gate_slope: float = 1.0
    max_pairs_per_chunk: int = 4_000_000
    eps: float = 1e-6

    def __post_init__(self) -> None:
        if not self.radius_sigmas > 0:
            raise ValueError(f"SplatConfig.radius_sigmas must be > 0, got {self.radius_sigmas}")
        for name in ("opacity_geometry", "opacity_gate"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"SplatConfig.{name} must be a bool, got {getattr(self, name)!r}")
        if self.opacity_gate and self.opacity_geometry:
            raise ValueError(
                "SplatConfig: opacity_gate and opacity_geometry are two ways of putting the opacity in "
                "the geometry; set one of them"
            )
        if not 0 < self.opacity_gate_tau < 1:
            raise ValueError(f"SplatConfig.opacity_gate_tau must be in (0, 1), got {self.opacity_gate_tau}")
        if not self.opacity_gate_slope > 0:
            raise ValueError(f"SplatConfig.opacity_gate_slope must be > 0, got {self.opacity_gate_slope}")
        if int(self.max_pairs_per_chunk) < 1:
            raise ValueError(f"SplatConfig.max_pairs_per_chunk must be >= 1, got {self.max_pairs_per_chunk}")
        if not 0 < self.eps < 1e-2:
            raise ValueError(f"SplatConfig.eps must be in (0, 0.01), got {self.eps}")

    @property
    def geometry_reads_opacity(self) -> bool:
        """Whether the geometry factor of a Gaussian depends on its opacity (not the constant 1)."""
        return self.opacity_geometry or self.opacity_gate


DEFAULT_SPLAT_CONFIG = SplatConfig()  # immutable (frozen): safe as a default argument
