"""Whether this process was forked from one that had imported torch (a fork-safety guard for mappers)."""

from __future__ import annotations

import os
import sys

_forked_after_torch = False  # this process was forked from one that had imported torch


def _note_fork() -> None:
    global _forked_after_torch
    _forked_after_torch = _forked_after_torch or "torch" in sys.modules


# Registered at import, not where torch is used: the mapper registry imports this module, and the
# env imports the registry, before any vector-env worker is forked.
os.register_at_fork(after_in_child=_note_fork)


def forked_after_torch() -> bool:
    """Whether this process was forked from one that had imported torch.

    Torch's OpenMP thread pool, once used in the parent, deadlocks in a forked child's first
    multi-threaded kernel; a mapper built in such a process should use one torch thread.
    """
    return _forked_after_torch
