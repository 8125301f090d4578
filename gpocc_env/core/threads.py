"""Thread pools of this process's torch, and of the math libraries of the processes it starts.

Two cores are shared by the env's workers, a learner and evaluations: a thread pool larger than the
free cores spin-waits on taken ones (the learned mapper's step measured several times slower with 2
torch threads per worker on 2 cores; an evaluation beside a 2-worker training run took 267 s an
episode on torch's 2 threads and 37 s on 1). :func:`torch_threads` sets torch's pool for a block of
work and gives the caller's back; :func:`one_thread_children` gives the processes started within a
block one thread per math library (NumPy's OpenBLAS, OpenMP, MKL), which size their pools when
they load.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

# The variables OpenBLAS (NumPy), OpenMP and MKL read when they load.
WORKER_THREAD_VARS: tuple[str, ...] = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """Within the block, torch runs on ``threads`` threads (None: as it is); the caller's count comes back after."""
    import torch  # here: the env's modules import this one without needing torch

    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextmanager
def one_thread_children() -> Iterator[None]:
    """Within the block, processes started from this one get one thread per math library.

    Sets :data:`WORKER_THREAD_VARS` to ``"1"`` (a value set already is kept) and restores the
    environment after the block; the calling process's own libraries are loaded and do not change.
    """
    saved = {name: os.environ.get(name) for name in WORKER_THREAD_VARS}
    for name in WORKER_THREAD_VARS:
        os.environ.setdefault(name, "1")
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
