"""Caches of scene voxelizations: an in-process LRU and an optional on-disk store.

The key is a hash of everything the result depends on (geometry, classes, kinds, voxel size and
the algorithm version), never the scene's name, so an edited scene never reads a stale grid.
Disk entries are ``.npz`` files written atomically (temporary file + rename), so concurrent worker
processes that voxelize the same scene cannot read a half-written file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)

ALGORITHM_VERSION = 1  # bump when voxelization results change
MEMORY_CACHE_SIZE = 8
CACHE_ENV_VAR = "GPOCC_CACHE"

_memory: OrderedDict[str, tuple[VoxelGridSpec, np.ndarray]] = OrderedDict()
_lock = threading.Lock()


def default_cache_dir() -> Path:
    """``$GPOCC_CACHE`` when set, else ``~/.cache/gpocc_env``; voxel grids go to its ``voxels/``."""
    root = os.environ.get(CACHE_ENV_VAR)
    return Path(root).expanduser() if root else Path.home() / ".cache" / "gpocc_env"


def scene_key(scene: SemanticScene, voxel_size: float) -> str:
    """Hex digest identifying the voxelization of ``scene`` at ``voxel_size``."""
    h = hashlib.sha1()
    h.update(f"v{ALGORITHM_VERSION}|{voxel_size:.9f}|{len(scene.parts)}".encode())
    for part in scene.parts:
        h.update(f"|{part.class_id}|{part.kind}|".encode())
        h.update(np.ascontiguousarray(part.mesh.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(part.mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def memory_get(key: str) -> tuple[VoxelGridSpec, np.ndarray] | None:
    with _lock:
        hit = _memory.get(key)
        if hit is not None:
            _memory.move_to_end(key)
        return hit


def memory_put(key: str, grid: VoxelGridSpec, labels: np.ndarray) -> None:
    with _lock:
        _memory[key] = (grid, labels)
        _memory.move_to_end(key)
        while len(_memory) > MEMORY_CACHE_SIZE:
            _memory.popitem(last=False)


def memory_clear() -> None:
    """Forget every in-memory entry (tests; memory pressure)."""
    with _lock:
        _memory.clear()


def _disk_path(cache_dir: Path, key: str) -> Path:
    return cache_dir / "voxels" / f"{key}.npz"


def disk_get(cache_dir: Path, key: str) -> tuple[VoxelGridSpec, np.ndarray] | None:
    path = _disk_path(cache_dir, key)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            grid = VoxelGridSpec.from_dict(json.loads(str(data["grid"])))
            labels = np.asarray(data["labels"], dtype=np.uint8)
        if labels.shape != grid.shape:
            raise ValueError(f"labels shape {labels.shape} != grid shape {grid.shape}")
        return grid, labels
    except Exception as err:  # a corrupt entry is recomputed, never trusted
        logger.warning("ignoring unreadable voxel cache entry %s: %s", path, err)
        return None


def disk_put(cache_dir: Path, key: str, grid: VoxelGridSpec, labels: np.ndarray) -> None:
    path = _disk_path(cache_dir, key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
        np.savez_compressed(tmp, labels=labels, grid=np.array(json.dumps(grid.to_dict())))
        os.replace(tmp, path)
    except OSError as err:  # a read-only or full disk only costs the cache
        logger.warning("could not write voxel cache entry %s: %s", path, err)
