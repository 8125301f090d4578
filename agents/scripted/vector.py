"""Scripted agents in vector envs: one agent per sub-env, reset when its sub-env's episode ends.

Works with Gymnasium vector envs (``infos`` a dict of arrays with ``_key`` masks, autoreset in the
next step) and SB3 ``VecEnv`` (``infos`` a list of dicts, reset within the step): pass the batch as
the env returns it and ``dones`` of the previous step.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from agents.scripted.base import ScriptedAgent


def split_observation(batch: Mapping[str, np.ndarray], i: int) -> dict[str, np.ndarray]:  # each [N, ...]
    """Sub-env ``i``'s observation from a batched ``Dict`` observation."""
    return {k: v[i] for k, v in batch.items()}


def split_info(infos: Mapping[str, Any] | Sequence[Mapping[str, Any]], i: int) -> dict[str, Any]:
    """Sub-env ``i``'s info from a Gymnasium (dict of arrays) or SB3 (list of dicts) batch."""
    if isinstance(infos, Mapping):
        out = {}
        for key, values in infos.items():
            if key.startswith("_"):
                continue
            mask = infos.get(f"_{key}")
            if mask is None or bool(mask[i]):
                # Gymnasium batches a nested dict (e.g. ``reward_terms``) as a nested dict of arrays.
                out[key] = split_info(values, i) if isinstance(values, Mapping) else values[i]
        return out
    return dict(infos[i]) if len(infos) > i else {}


class VectorAgents:
    """Batched ``act`` over ``n`` independent agents.

    Args:
        make: ``make(i) -> agent`` for sub-env ``i``.
        n: Number of sub-envs.
        seed: Agent ``i`` is reset with ``seed + i`` (and later episodes with ``seed + i + n * k``).
    """

    def __init__(self, make: Callable[[int], ScriptedAgent], n: int, seed: int | None = None) -> None:
        if n <= 0:
            raise ValueError(f"VectorAgents: n must be positive, got {n}")
        self.agents = [make(i) for i in range(n)]
        self.seed = seed
        self._episodes = np.zeros(n, dtype=np.int64)
        for i, a in enumerate(self.agents):
            a.reset(None if seed is None else seed + i)

    def __len__(self) -> int:
        return len(self.agents)

    def act(
        self,
        observations: Mapping[str, np.ndarray],
        infos: Mapping[str, Any] | Sequence[Mapping[str, Any]],
        dones: np.ndarray | None = None,  # [N] bool: the previous step ended sub-env i's episode
    ) -> np.ndarray:
        """``[N]`` int64 actions; agents whose episode just ended are reset first."""
        n = len(self.agents)
        if dones is not None:
            for i in np.flatnonzero(np.asarray(dones, dtype=bool)):
                self._episodes[i] += 1
                s = None if self.seed is None else self.seed + int(i) + n * int(self._episodes[i])
                self.agents[i].reset(s)
        return np.array(
            [
                a.act(split_observation(observations, i), split_info(infos, i))
                for i, a in enumerate(self.agents)
            ],
            dtype=np.int64,
        )
