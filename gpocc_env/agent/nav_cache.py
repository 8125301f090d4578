"""An on-disk cache of navigation grids, so that a later run on the same scene skips the raster.

The key hashes everything the grid depends on: every part's class, vertices and faces, the floor
polygons and height, the agent config and :data:`NAV_ALGORITHM_VERSION`, never the scene's name.
Entries are ``<cache>/navigation/<key>.npz`` (the cache root of the voxel cache, ``$GPOCC_CACHE``
or ``~/.cache/gpocc_env``), written atomically (temporary file + rename); an unreadable entry is
rebuilt, never trusted.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import threading
from pathlib import Path

import numpy as np

from gpocc_env.agent.config import AgentConfig
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)

NAV_ALGORITHM_VERSION = 1  # bump when the raster or the clearance rule changes
_ARRAYS = ("origin", "obstacles", "clearance", "free", "reachable")


def navigation_key(scene: SemanticScene, agent: AgentConfig) -> str:
    """Hex digest of everything the navigation grid of ``scene`` for ``agent`` depends on."""
    h = hashlib.sha1()
    fields = sorted(dataclasses.asdict(agent).items())
    h.update(f"nav{NAV_ALGORITHM_VERSION}|{fields}|{scene.floor_z:.9f}|{len(scene.parts)}".encode())
    for part in scene.parts:
        h.update(f"|{part.class_id}|".encode())
        h.update(np.ascontiguousarray(part.mesh.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(part.mesh.faces, dtype=np.int64).tobytes())
    for poly in scene.floor_polygons:
        h.update(np.ascontiguousarray(poly, dtype=np.float64).tobytes())
    return h.hexdigest()


def _path(cache_dir: Path, key: str) -> Path:
    return Path(cache_dir) / "navigation" / f"{key}.npz"


def nav_get(cache_dir: Path, key: str) -> dict[str, np.ndarray] | None:
    """The stored arrays of ``key`` (``origin``, ``obstacles``, ``clearance``, ``free``, ``reachable``), or None."""
    path = _path(cache_dir, key)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {k: np.asarray(data[k]) for k in _ARRAYS}
        shape = out["obstacles"].shape
        if any(out[k].shape != shape for k in ("clearance", "free", "reachable")) or out["origin"].shape != (
            2,
        ):
            raise ValueError("arrays of different shapes")
        return out
    except Exception as err:  # a corrupt entry is rebuilt, never trusted
        logger.warning("ignoring unreadable navigation cache entry %s: %s", path, err)
        return None


def nav_put(cache_dir: Path, key: str, arrays: dict[str, np.ndarray]) -> None:
    path = _path(cache_dir, key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.{threading.get_ident()}.tmp.npz")
        np.savez_compressed(tmp, **{k: arrays[k] for k in _ARRAYS})
        os.replace(tmp, path)
    except OSError as err:  # a read-only or full disk only costs the cache
        logger.warning("could not write navigation cache entry %s: %s", path, err)
