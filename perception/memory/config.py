"""Configuration of the incremental Gaussian memory (paper sec:online, docs/architecture.md §3 "Memory defaults")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gpocc_env.core.config import StrictConfig

MemoryMode = Literal["bounded", "paper"]
MEMORY_MODES: tuple[str, ...] = ("bounded", "paper")


@dataclass(frozen=True)
class MemoryConfig(StrictConfig):
    """How each frame's world-frame Gaussians are fused into the global memory.

    Attributes:
        merge_radius: ``epsilon``, metres: a new Gaussian is a neighbour of a memory Gaussian when
            their means are at most this far apart (paper: 0.02 m).
        max_neighbours: At most this many new neighbours (nearest first) per memory Gaussian (3).
        gamma: Weight of the memory's own value in the fusion (0.1; < 0.5 favours the new frame).
        mode: ``"paper"``: the paper's rule exactly (the memory grows with every frame, its stated
            limitation). ``"bounded"`` (default): the paper's rule, then a per-cell budget keeps the
            memory proportional to the observed volume.
        cell_size: Bounded mode: edge of the budget cells, metres (the 0.08 m voxel; the learned
            mapper aligns the cells to its scene grid, so the budget is per voxel).
        cell_budget: Bounded mode: at most this many Gaussians per budget cell; the weakest
            (lowest confidence x opacity) beyond it are merged into their nearest kept neighbour in
            the cell by moment matching.
    """

    merge_radius: float = 0.02
    max_neighbours: int = 3
    gamma: float = 0.1
    mode: MemoryMode = "bounded"
    cell_size: float = 0.08
    cell_budget: int = 4

    def __post_init__(self) -> None:
        if not self.merge_radius > 0:
            raise ValueError(f"MemoryConfig.merge_radius must be > 0 metres, got {self.merge_radius}")
        if int(self.max_neighbours) < 1:
            raise ValueError(f"MemoryConfig.max_neighbours must be >= 1, got {self.max_neighbours}")
        if not 0 < self.gamma < 1:
            raise ValueError(
                f"MemoryConfig.gamma must be in (0, 1) (paper: gamma in (0, 1)), got {self.gamma}"
            )
        if self.mode not in MEMORY_MODES:
            raise ValueError(f"MemoryConfig.mode must be one of {MEMORY_MODES}, got {self.mode!r}")
        if not self.cell_size > 0:
            raise ValueError(f"MemoryConfig.cell_size must be > 0 metres, got {self.cell_size}")
        if int(self.cell_budget) < 1:
            raise ValueError(f"MemoryConfig.cell_budget must be >= 1, got {self.cell_budget}")


DEFAULT_MEMORY_CONFIG = MemoryConfig()  # immutable (frozen): safe as a default argument
