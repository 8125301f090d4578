"""Growable storage of the memory's Gaussians: capacity-doubling tensors with free-by-flag slots.

Appending ``n`` Gaussians costs O(n) amortised (the buffers double when full), reading or writing
a set of slots costs O(its size), so a frame's update never copies the whole memory. Removed slots
are flagged dead; :meth:`GaussianStore.compact` squeezes them out when the owner decides to
(amortised O(1) per removal when done once dead slots outnumber live ones).

Change journal (``track_changes=True``): the store remembers, since the last
:meth:`GaussianStore.take_changes`, the value every slot had before its first write or removal, and
which slots were appended or written. ``take_changes`` then gives the *net* change: the old values of
the Gaussians that changed or went away, and the current values of those that changed or appeared;
a Gaussian appended and removed within one window appears in neither. Readers that keep something
derived from the memory (the mapper's running occupancy field) update it from these two sets
instead of re-reading the whole memory. The cost is O(changed slots).
"""

from __future__ import annotations

from dataclasses import fields

import torch
from torch import Tensor

from perception.gaussians.gaussians import NUM_SEMANTIC_CLASSES, Gaussians

_WIDTHS = {"means": 3, "scales": 3, "rotations": 4, "opacities": 0, "semantics": NUM_SEMANTIC_CLASSES}


class GaussianStore:
    """Slots ``0 .. size - 1`` of Gaussians, each alive or dead."""

    def __init__(
        self, device: torch.device, dtype: torch.dtype, capacity: int = 1024, track_changes: bool = False
    ) -> None:
        self.device, self.dtype = device, dtype
        self._buffers = {name: self._alloc(capacity, w) for name, w in _WIDTHS.items()}
        self._alive = torch.zeros(capacity, dtype=torch.bool, device=device)
        self.size = 0  # high-water mark of used slots
        self.num_alive = 0
        self.track_changes = bool(track_changes)
        self._touched = torch.zeros(
            capacity, dtype=torch.bool, device=device
        )  # written / appended since take
        self._old: list[Gaussians] = []  # values before the first change of each touched live slot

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
        touched = torch.zeros(cap, dtype=torch.bool, device=self.device)
        touched[: self.size] = self._touched[: self.size]
        self._touched = touched

    def append(self, g: Gaussians) -> Tensor:
        """Store ``g`` in new slots; returns their indices ``[len(g)]``."""
        n = len(g)
        self._reserve(self.size + n)
        idx = torch.arange(self.size, self.size + n, device=self.device)
        self.write(idx, g)  # not alive yet: nothing to remember
        self._alive[idx] = True
        self.size += n
        self.num_alive += n
        return idx

    def read(self, idx: Tensor) -> Gaussians:
        """The Gaussians in slots ``idx``."""
        return Gaussians(**{name: self._buffers[name].index_select(0, idx) for name in _WIDTHS})

    def write(self, idx: Tensor, g: Gaussians) -> None:
        """Overwrite slots ``idx`` with ``g``."""
        self._remember(idx)
        for f in fields(Gaussians):
            self._buffers[f.name].index_copy_(0, idx, getattr(g, f.name).to(self.dtype))

    def means(self, idx: Tensor) -> Tensor:  # -> [n, 3]
        return self._buffers["means"].index_select(0, idx)  # index_select: ~3x a gather by []

    def remove(self, idx: Tensor) -> None:
        """Flag slots dead (they keep their index until :meth:`compact`)."""
        idx = idx[self._alive[idx]]
        self._remember(idx)
        self._alive[idx] = False
        self.num_alive -= int(idx.numel())

    def _remember(self, idx: Tensor) -> None:
        """Journal: keep the current value of the live, not yet touched slots among ``idx``; mark all touched."""
        if not self.track_changes or idx.numel() == 0:
            return
        first = idx[self._alive[idx] & ~self._touched[idx]]
        if first.numel():
            self._old.append(self.read(first))
        self._touched[idx] = True

    def take_changes(self) -> tuple[Gaussians, Gaussians]:
        """``(gone, appeared)`` since the last call (module docstring); starts a new window.

        ``gone`` holds the old values of the Gaussians that were changed or removed, ``appeared`` the
        current values of those that were changed or appended and are alive.
        """
        if not self.track_changes:
            raise RuntimeError("GaussianStore.take_changes: the store was made with track_changes=False")
        gone = Gaussians.cat(self._old) if self._old else self.read(self._empty_index())
        touched = torch.nonzero(self._touched[: self.size] & self._alive[: self.size]).squeeze(-1)
        appeared = self.read(touched)
        self._old = []
        self._touched[: self.size] = False
        return gone, appeared

    def _empty_index(self) -> Tensor:
        return torch.zeros(0, dtype=torch.long, device=self.device)

    def alive_indices(self) -> Tensor:  # -> [num_alive]
        return torch.nonzero(self._alive[: self.size]).squeeze(-1)

    def compact(self) -> Tensor:
        """Squeeze out dead slots; returns the old index of every slot that remains (new order)."""
        keep = self.alive_indices()
        for name in _WIDTHS:
            self._buffers[name][: keep.numel()] = self._buffers[name][keep].clone()
        self._touched[: keep.numel()] = self._touched[keep].clone()
        self._touched[keep.numel() : self.size] = False
        self._alive[: self.size] = False
        self._alive[: keep.numel()] = True
        self.size = self.num_alive = int(keep.numel())
        return keep

    def clear(self) -> None:
        """Forget every slot and the journal (the readers start again from an empty memory)."""
        self._alive.zero_()
        self._touched.zero_()
        self._old = []
        self.size = self.num_alive = 0
