"""Growable storage of the memory's Gaussians: capacity-doubling tensors with free-by-flag slots.

Appending ``n`` Gaussians costs O(n) amortised (the buffers double when full), reading or writing
a set of slots costs O(its size), so a frame's update never copies the whole memory. Removed slots
are flagged dead; :meth:`GaussianStore.compact` squeezes them out when the owner decides to
(amortised O(1) per removal when done once dead slots outnumber live ones).
"""

from __future__ import annotations

from dataclasses import fields

import torch
from torch import Tensor

from perception.gaussians.gaussians import NUM_SEMANTIC_CLASSES, Gaussians

_WIDTHS = {"means": 3, "scales": 3, "rotations": 4, "opacities": 0, "semantics": NUM_SEMANTIC_CLASSES}


class GaussianStore:
    """Slots ``0 .. size - 1`` of Gaussians, each alive or dead."""

    def __init__(self, device: torch.device, dtype: torch.dtype, capacity: int = 1024) -> None:
        self.device, self.dtype = device, dtype
        self._buffers = {name: self._alloc(capacity, w) for name, w in _WIDTHS.items()}
        self._alive = torch.zeros(capacity, dtype=torch.bool, device=device)
        self.size = 0  # high-water mark of used slots
        self.num_alive = 0

    def _alloc(self, capacity: int, width: int) -> Tensor:
        shape = (capacity, width) if width else (capacity,)
        return torch.zeros(shape, dtype=self.dtype, device=self.device)

    @property
    def capacity(self) -> int:
        return int(self._alive.numel())

    @property
    def num_dead(self) -> int:
        return self.size - self.num_alive

    def _reserve(self, n: int) -> None:
        if n <= self.capacity:
            return
        cap = max(n, 2 * self.capacity)
        for name, w in _WIDTHS.items():
            grown = self._alloc(cap, w)
            grown[: self.size] = self._buffers[name][: self.size]
            self._buffers[name] = grown
        alive = torch.zeros(cap, dtype=torch.bool, device=self.device)
        alive[: self.size] = self._alive[: self.size]
        self._alive = alive

    def append(self, g: Gaussians) -> Tensor:
        """Store ``g`` in new slots; returns their indices ``[len(g)]``."""
        n = len(g)
        self._reserve(self.size + n)
        idx = torch.arange(self.size, self.size + n, device=self.device)
        self.write(idx, g)
        self._alive[idx] = True
        self.size += n
        self.num_alive += n
        return idx

    def read(self, idx: Tensor) -> Gaussians:
        """The Gaussians in slots ``idx``."""
        return Gaussians(**{name: self._buffers[name][idx] for name in _WIDTHS})

    def write(self, idx: Tensor, g: Gaussians) -> None:
        """Overwrite slots ``idx`` with ``g``."""
        for f in fields(Gaussians):
            self._buffers[f.name][idx] = getattr(g, f.name).to(self.dtype)

    def means(self, idx: Tensor) -> Tensor:  # -> [n, 3]
        return self._buffers["means"][idx]

    def remove(self, idx: Tensor) -> None:
        """Flag slots dead (they keep their index until :meth:`compact`)."""
        idx = idx[self._alive[idx]]
        self._alive[idx] = False
        self.num_alive -= int(idx.numel())

    def alive_indices(self) -> Tensor:  # -> [num_alive]
        return torch.nonzero(self._alive[: self.size]).squeeze(-1)

    def compact(self) -> Tensor:
        """Squeeze out dead slots; returns the old index of every slot that remains (new order)."""
        keep = self.alive_indices()
        for name in _WIDTHS:
            self._buffers[name][: keep.numel()] = self._buffers[name][keep].clone()
        self._alive[: self.size] = False
        self._alive[: keep.numel()] = True
        self.size = self.num_alive = int(keep.numel())
        return keep

    def clear(self) -> None:
        self._alive.zero_()
        self.size = self.num_alive = 0
