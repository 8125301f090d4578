"""A spatial hash of cell -> members, in torch tensors, updated incrementally.

Used by the Gaussian memory for the neighbour search of sec:online and for the bounded mode's
per-cell budget. The cost of an insert or a query grows with the number of points inserted or
queried (and the members of the cells touched), not with the total number of members:

- an open-addressing table (linear probing, load <= 1/4, doubled when fuller) maps a cell key to
  the head of a linked list of nodes;
- every insert appends nodes; a member that moves (or is removed) leaves its old node behind as
  stale: a node is live iff ``member_node[node_member[node]] == node``;
- when stale nodes outnumber live ones the lists are rebuilt (amortised O(1) per insert).

All operations are vectorised; the Python loops run once per probe step or list step, not per
element.
"""

from __future__ import annotations

import torch
from torch import Tensor

_EMPTY = -1
_WINDOW = 8  # slots examined per probing step
_OFFSET = 1 << 20  # cell coordinates in [-2^20, 2^20) are packed into 21 bits each


def cell_keys(cells: Tensor) -> Tensor:  # [N, 3] int64 cell coordinates -> [N] int64 keys
    """Pack integer cell coordinates into one int64 key per cell."""
    c = cells + _OFFSET
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def _slot_hash(keys: Tensor, mask: int) -> Tensor:
    """A 64-bit mix (xor-shift-multiply, wrapping int64 arithmetic) so every key bit reaches the slot bits."""
    h = (keys ^ (keys >> 31)) * 0x5851F42D4C957F2D
    h = (h ^ (h >> 29)) * 0x2545F4914F6CDD1D
    return (h ^ (h >> 32)) & mask


class CellHash:
    """Members (non-negative ints, e.g. memory slots) grouped by cell key."""

    def __init__(self, device: torch.device | str = "cpu", table_size: int = 1 << 12) -> None:
        self.device = torch.device(device)
        self.clear(table_size)

    def clear(self, table_size: int = 1 << 12) -> None:
        size = 1 << max(4, (table_size - 1).bit_length())
        self._keys = torch.full((size,), _EMPTY, dtype=torch.long, device=self.device)
        self._head = torch.full((size,), _EMPTY, dtype=torch.long, device=self.device)
        self._used_slots = 0
        self._node_member = torch.empty(0, dtype=torch.long, device=self.device)
        self._node_next = torch.empty(0, dtype=torch.long, device=self.device)
        self._num_nodes = 0
        self._member_node = torch.empty(0, dtype=torch.long, device=self.device)
        self._member_key = torch.empty(0, dtype=torch.long, device=self.device)
        self._num_live = 0

    # --- table -----------------------------------------------------------------------------------
    def _find_slots(self, keys: Tensor, insert: bool) -> Tensor:  # [Q] unique keys -> [Q] slots (-1 absent)
        """Linear probing, ``_WINDOW`` slots per step so that a probe sequence takes one or two steps."""
        mask = self._keys.numel() - 1
        window = torch.arange(_WINDOW, device=self.device)
        slots = _slot_hash(keys, mask)
        result = torch.full_like(keys, _EMPTY)
        active = torch.arange(keys.numel(), device=self.device)
        while active.numel() > 0:
            s, k = slots[active], keys[active]
            at = self._keys[(s.unsqueeze(1) + window) & mask]  # [A, W]
            stop = (at == k.unsqueeze(1)) | (at == _EMPTY)
            hit = stop.any(dim=1)
            first = stop.to(torch.uint8).argmax(dim=1)  # first match-or-empty in the window
            slot = (s + first) & mask
            is_match = hit & (at.gather(1, first.unsqueeze(1)).squeeze(1) == k)
            result[active[is_match]] = slot[is_match]
            done = is_match.clone()
            is_empty = hit & ~is_match
            if insert and bool(is_empty.any()):
                # Claim the empty slots; when several keys race for one slot the last write wins
                # and the others probe on from there.
                self._keys[slot[is_empty]] = k[is_empty]
                won = is_empty & (self._keys[slot] == k)
                result[active[won]] = slot[won]
                self._used_slots += int(won.sum())
                done |= won
                next_slot = torch.where(hit, slot, (s + _WINDOW) & mask)
            else:
                done |= is_empty  # absent key: result stays -1 (never the case when inserting)
                next_slot = (s + _WINDOW) & mask
            keep = ~done
            active = active[keep]
            slots[active] = next_slot[keep]
        return result

    def _grow_table(self, extra: int) -> None:
        if 4 * (self._used_slots + extra) <= self._keys.numel():  # load <= 1/4: short probes
            return
        live = self._live_pairs()
        self._keys = torch.full((self._keys.numel() * 2,), _EMPTY, dtype=torch.long, device=self.device)
        while 4 * (self._used_slots + extra) > self._keys.numel():
            self._keys = torch.full((self._keys.numel() * 2,), _EMPTY, dtype=torch.long, device=self.device)
        self._rebuild(*live)

    # --- members ---------------------------------------------------------------------------------
    def _ensure_member_capacity(self, n: int) -> None:
        if n <= self._member_node.numel():
            return
        cap = max(n, 2 * self._member_node.numel(), 1024)
        grow = cap - self._member_node.numel()
        self._member_node = torch.cat(
            [self._member_node, torch.full((grow,), _EMPTY, dtype=torch.long, device=self.device)]
        )
        self._member_key = torch.cat(
            [self._member_key, torch.full((grow,), _EMPTY, dtype=torch.long, device=self.device)]
        )

    def _ensure_node_capacity(self, n: int) -> None:
        if n <= self._node_member.numel():
            return
        cap = max(n, 2 * self._node_member.numel(), 1024)
        grow = cap - self._node_member.numel()
        self._node_member = torch.cat(
            [self._node_member, torch.empty(grow, dtype=torch.long, device=self.device)]
        )
        self._node_next = torch.cat(
            [self._node_next, torch.empty(grow, dtype=torch.long, device=self.device)]
        )

    def insert(self, members: Tensor, keys: Tensor) -> None:
        """Put ``members [n]`` (distinct) into the cells ``keys [n]``; a member already present moves
        (or, when its cell is unchanged, stays untouched)."""
        if members.numel() == 0:
            return
        self._ensure_member_capacity(int(members.max()) + 1)
        moved = (self._member_node[members] < 0) | (self._member_key[members] != keys)
        if not bool(moved.all()):  # members staying in their cell keep their node
            members, keys = members[moved], keys[moved]
            if members.numel() == 0:
                return
        unique_keys, inverse = torch.unique(keys, return_inverse=True)
        self._grow_table(unique_keys.numel())
        self._num_live -= int((self._member_node[members] >= 0).sum())  # moving members
        slot = self._find_slots(unique_keys, insert=True)[inverse]
        order = torch.argsort(slot, stable=True)
        slot, members_sorted = slot[order], members[order]
        n = members.numel()
        self._ensure_node_capacity(self._num_nodes + n)
        nodes = torch.arange(self._num_nodes, self._num_nodes + n, device=self.device)
        last = torch.ones(n, dtype=torch.bool, device=self.device)
        last[:-1] = slot[1:] != slot[:-1]
        first = torch.ones(n, dtype=torch.bool, device=self.device)
        first[1:] = slot[1:] != slot[:-1]
        self._node_member[nodes] = members_sorted
        self._node_next[nodes] = torch.where(last, self._head[slot], nodes + 1)
        self._head[slot[first]] = nodes[first]
        self._member_node[members_sorted] = nodes
        self._member_key[members] = keys
        self._num_nodes += n
        self._num_live += n
        if self._num_nodes > 2 * max(self._num_live, 512):
            self._rebuild(*self._live_pairs())

    def remove(self, members: Tensor) -> None:
        """Take ``members`` out of the hash (their nodes become stale)."""
        if members.numel() == 0:
            return
        present = members[members < self._member_node.numel()]
        present = present[self._member_node[present] >= 0]
        self._member_node[present] = _EMPTY
        self._num_live -= int(present.numel())

    def key_of(self, members: Tensor) -> Tensor:  # [n] -> [n] current cell key (-1 if absent)
        return self._member_key[members]

    def __len__(self) -> int:
        return self._num_live

    def query(self, keys: Tensor) -> tuple[Tensor, Tensor]:
        """All live members of the cells ``keys [Q]``.

        Returns:
            ``(query_index [P], member [P])``: pairs, one per member of each queried cell.
        """
        unique_keys, inverse = torch.unique(keys, return_inverse=True)
        slots = self._find_slots(unique_keys, insert=False)
        heads = torch.where(slots >= 0, self._head[slots.clamp_min(0)], _EMPTY)
        q_out, m_out = [], []
        # Walk all lists in lockstep: one step per list element.
        which = torch.arange(unique_keys.numel(), device=self.device)
        cur = heads
        alive = cur >= 0
        which, cur = which[alive], cur[alive]
        while cur.numel() > 0:
            member = self._node_member[cur]
            live = self._member_node[member] == cur
            q_out.append(which[live])
            m_out.append(member[live])
            cur = self._node_next[cur]
            alive = cur >= 0
            which, cur = which[alive], cur[alive]
        if not q_out:
            empty = torch.empty(0, dtype=torch.long, device=self.device)
            return empty, empty
        cell_idx, members = torch.cat(q_out), torch.cat(m_out)
        # Join back: every query gets the members of its (unique) cell.
        by_cell = torch.argsort(cell_idx, stable=True)
        members = members[by_cell]
        counts = torch.bincount(cell_idx, minlength=unique_keys.numel())
        starts = torch.cumsum(counts, 0) - counts
        per_query = counts[inverse]
        total = int(per_query.sum())
        q_index = torch.repeat_interleave(torch.arange(keys.numel(), device=self.device), per_query)
        within = torch.arange(total, device=self.device) - torch.repeat_interleave(
            torch.cumsum(per_query, 0) - per_query, per_query
        )
        m_index = members[starts[inverse][q_index] + within]
        return q_index, m_index

    # --- maintenance -----------------------------------------------------------------------------
    def _live_pairs(self) -> tuple[Tensor, Tensor]:
        members = torch.nonzero(self._member_node >= 0).squeeze(-1)
        return members, self._member_key[members]

    def _rebuild(self, members: Tensor, keys: Tensor) -> None:
        """Drop stale nodes: re-insert the live members into fresh lists (O(live))."""
        self._keys.fill_(_EMPTY)
        self._head = torch.full_like(self._keys, _EMPTY)
        self._used_slots = 0
        self._num_nodes = 0
        self._num_live = 0
        self._member_node.fill_(_EMPTY)
        if members.numel():
            self.insert(members, keys)
