"""Shared pieces of Gaussian-to-occupancy: per-Gaussian terms and the final 12-way composition.

GaussianFormer-2's probabilistic superposition (docs/architecture.md §3 "Gaussian-to-occupancy"; paper
sec:gs2occ): for a voxel centre ``x`` and Gaussians ``i``

    g_i(x)   = exp(-1/2 (x - mu_i)^T Sigma_i^-1 (x - mu_i))
    occ(x)   = 1 - prod_i (1 - alpha_i g_i(x))        alpha_i = 1 (default), a_i (opacity_geometry)
                                                       or a soft step of a_i at tau (opacity_gate)
    p_i(x)   = a_i sqrt(det Sigma_i^-1) g_i(x)         semantic mixture prior
    sem_c(x) = sum_i p_i c_ic / sum_i p_i              c_i = softmax of the semantic logits
    out(x)   = [1 - occ, occ * sem_1 .. occ * sem_11]

Both the sparse and the dense path accumulate three per-voxel sums, ``L = sum log(1 - alpha g)``,
``W = sum p`` and ``S_c = sum p c_c`` (13 channels), and :func:`compose_probabilities` turns them
into the 12-way output. The prior ``sqrt(det Sigma^-1) = 1 / (s_x s_y s_z)`` is multiplied by
``voxel^3`` (a constant that cancels in ``sem``) so ``W`` stays O(1) next to ``eps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from gpocc_env.core.grid import VoxelGridSpec
from perception.gaussians.gaussians import NUM_SEMANTIC_CLASSES, Gaussians
from perception.splatting.config import SplatConfig

NUM_FIELD_CHANNELS: int = 2 + NUM_SEMANTIC_CLASSES  # L, W, S_1..S_11
NUM_OUTPUT_CLASSES: int = 1 + NUM_SEMANTIC_CLASSES  # empty + 11


@dataclass(frozen=True)
class TorchGrid:
    """A :class:`VoxelGridSpec` as tensors (grid-to-world rotation, origin) on a device and dtype."""

    origin: Tensor  # [3] world
    rotation: Tensor  # [3, 3] grid -> world
    voxel_size: float
    shape: tuple[int, int, int]

    @staticmethod
    def from_spec(grid: VoxelGridSpec, device: torch.device, dtype: torch.dtype) -> TorchGrid:
        return TorchGrid(
            origin=torch.tensor(grid.origin.copy(), device=device, dtype=dtype),
            rotation=torch.tensor(grid.rotation.copy(), device=device, dtype=dtype),
            voxel_size=float(grid.voxel_size),
            shape=grid.shape,
        )

    @property
    def num_voxels(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]

    def centers(self) -> Tensor:  # -> [X, Y, Z, 3] world
        axes = [
            (torch.arange(n, device=self.origin.device, dtype=self.origin.dtype) + 0.5) * self.voxel_size
            for n in self.shape
        ]
        local = torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1)
        return local @ self.rotation.T + self.origin


def check_inputs(g: Gaussians, grid: VoxelGridSpec, config: SplatConfig) -> None:
    """Raise clear errors for inputs the splatting cannot use."""
    if not isinstance(g, Gaussians):
        raise TypeError(f"gaussians_to_occupancy expects a Gaussians, got {type(g).__name__}")
    if not isinstance(grid, VoxelGridSpec):
        raise TypeError(f"gaussians_to_occupancy expects a VoxelGridSpec grid, got {type(grid).__name__}")
    if not isinstance(config, SplatConfig):
        raise TypeError(f"gaussians_to_occupancy expects a SplatConfig, got {type(config).__name__}")
    g.validate()


def mixture_weights(g: Gaussians, voxel_size: float, config: SplatConfig) -> tuple[Tensor, Tensor, Tensor]:
    """Per-Gaussian constants of the superposition.

    Returns:
        ``(w [N], alpha [N], c [N, 11])``: the prior scale ``a * voxel^3 / (s_x s_y s_z)``, the
        geometry factor (1 or the opacity) and the class probabilities.
    """
    w = g.opacities * (voxel_size**3) / g.scales.prod(dim=-1)
    return w, geometry_factor(g.opacities, config), g.semantic_probs()


def geometry_factor(
    opacities: Tensor,  # [N] in (0, 1)
    config: SplatConfig,
) -> Tensor:  # -> [N] alpha_i of occ = 1 - prod(1 - alpha_i g_i)
    """The geometry factor: 1, the opacity (``opacity_geometry``) or its soft step at tau (``opacity_gate``)."""
    if config.opacity_geometry:
        return opacities
    if config.opacity_gate:
        a = opacities.clamp(1e-7, 1.0 - 1e-6)  # the logit stays finite, and so does its gradient
        tau = config.opacity_gate_tau
        logit_tau = math.log(tau / (1.0 - tau))
        return torch.sigmoid(config.opacity_gate_slope * (torch.log(a) - torch.log1p(-a) - logit_tau))
    return torch.ones_like(opacities)


def compose_probabilities(fields: Tensor, shape: tuple[int, int, int], eps: float) -> Tensor:
    """``[V, 13]`` sums (L, W, S) -> ``[X, Y, Z, 12]`` probabilities (class 0 = empty), rows sum to 1.

    The semantic width is the sums' (``[V, 2 + S]`` -> ``[..., 1 + S]``; S = 16 for the outdoor classes).
    """
    log_free, weight, sem_sum = fields[:, 0], fields[:, 1], fields[:, 2:]
    free = torch.exp(log_free)  # prod_i (1 - alpha_i g_i)
    occ = -torch.expm1(log_free)  # 1 - prod, accurate when occ is small
    sem = (sem_sum + eps / sem_sum.shape[-1]) / (weight + eps).unsqueeze(-1)
    probs = torch.cat([free.unsqueeze(-1), occ.unsqueeze(-1) * sem], dim=-1)
    return probs.reshape(*shape, 1 + sem_sum.shape[-1])


def labels_from_probabilities(
    probs: Tensor,  # [..., 12] probabilities, class 0 = empty, rows sum to 1
    occupancy_threshold: float | None = None,
) -> Tensor:  # -> [...] int64 class ids
    """Class ids of a ``[..., 12]`` occupancy output.

    Args:
        probs: The splatted probabilities (:func:`compose_probabilities`).
        occupancy_threshold: None (the paper, GaussianFormer-2): the argmax over the 12 channels.
            A value ``tau`` in (0, 1): a voxel is occupied when ``occ = 1 - p_empty > tau``, and then
            takes the argmax of the 11 semantic channels. The embodied memory splats the Gaussians of
            every frame together, so ``occ = 1 - prod(1 - g_i)`` grows with each frame that hedged a
            surface; a tau calibrated on the train split undoes that over-count
            (``benchmarks/embodied_calibration.py``).
    """
    if occupancy_threshold is None:
        return torch.argmax(probs, dim=-1)
    semantic = torch.argmax(probs[..., 1:], dim=-1) + 1
    return torch.where(probs[..., 0] < 1.0 - occupancy_threshold, semantic, torch.zeros_like(semantic))


def check_occupancy_threshold(value: float | None, owner: str) -> None:
    """Raise a clear error unless ``value`` is None or a float in (0, 1); ``owner`` names the field."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < float(value) < 1.0:
        raise ValueError(
            f"{owner} must be None (argmax, the paper's rule) or a probability in (0, 1), got {value!r}"
        )
