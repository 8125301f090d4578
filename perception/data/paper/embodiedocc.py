"""EmbodiedOcc-ScanNet: per scene a global grid, per frame its local labels and its mask on the global grid.

- ``global_occ_package/<scene>.pkl``: ``scene_dim`` ``[X, Y, Z]``, ``global_labels`` ``[X, Y, Z]``
  (0 empty, 255 unknown, not swapped), ``global_pts`` ``[X, Y, Z, 3]`` the world position of each
  voxel, ``valid_img_paths`` (the scene's images), ``global_mask`` ``[X, Y, Z]`` (the union of the
  frames' masks);
- ``streme_occ_new_package/<phase>/<scene>_<idx>_new.pkl``: ``local_label`` (60 x 60 x 36, axes 0 and
  1 swapped) and ``mask_in_global`` (``[X, Y, Z]`` bool, the frame's observed voxels);
- ``gathered_data/<scene>/<idx>.pkl`` and ``posed_images/<scene>/<idx>.jpg`` / ``.png`` as Occ-ScanNet
  (:mod:`perception.data.paper.occscannet`); ``<phase>_online.txt`` lists the scenes.

The global grid's origin: the EmbodiedOcc loader takes the minimum of ``global_pts`` as the scene's
origin and ``0.08 * scene_dim`` as its size, so ``global_pts`` holds each voxel's minimum corner
(``origin + index * 0.08``, the ``vox2world`` rule of ISO / MonoScene); the exporter writes them so
and the reader takes ``min(global_pts)`` as the grid's corner.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gpocc_env.core.grid import VOXEL_SIZE, VoxelGridSpec
from perception.data.paper.layout_io import need, read_pickle, swap_xy, write_pickle
from perception.data.paper.occscannet import frame_name, image_path, read_frame, write_frame_files
from perception.data.shards import DatasetError

logger = logging.getLogger(__name__)

GLOBAL_DIR = "global_occ_package"
STREAM_DIR = "streme_occ_new_package"


def write_embodiedocc_scene(root: Path, scene: str, original: dict, paper: dict, phase: str) -> None:
    """Every file of one scene (see the module docstring)."""
    shape = tuple(int(s) for s in paper["scene_shape"])
    g2w = np.asarray(paper["scene_grid_to_world"], dtype=np.float64)
    grid = VoxelGridSpec(g2w[:3, 3], VOXEL_SIZE, shape)  # type: ignore[arg-type]
    n = int(np.prod(shape))
    observed = np.unpackbits(paper["observed_bits"], axis=-1, count=n).astype(bool).reshape(-1, *shape)
    corners = grid.centers() - VOXEL_SIZE / 2.0
    frames = [frame_name(i) for i in range(len(paper["rgb"]))]
    write_pickle(
        root / GLOBAL_DIR / f"{scene}.pkl",
        {
            "scene_dim": list(shape),
            "global_labels": np.asarray(paper["scene_labels"], dtype=np.uint8),
            "global_pts": corners,
            "valid_img_paths": [str(image_path(root, scene, f).relative_to(root)) for f in frames],
            "global_mask": observed.any(axis=0),
        },
    )
    for i, frame in enumerate(frames):
        write_frame_files(root, scene, frame, original, paper, i)
        write_pickle(
            root / STREAM_DIR / phase / f"{scene}_{frame}_new.pkl",
            {"local_label": swap_xy(paper["local_labels"][i]), "mask_in_global": observed[i]},
        )


def scene_list(root: Path, phase: str) -> list[str]:
    listing = root / f"{phase}_online.txt"
    if listing.is_file():
        return [s.strip() for s in listing.read_text().splitlines() if s.strip()]
    pkls = sorted((root / GLOBAL_DIR).glob("*.pkl"))
    if not pkls:
        raise DatasetError(
            f"{root}: no {phase}_online.txt and no {GLOBAL_DIR}/*.pkl: not an EmbodiedOcc-ScanNet folder"
        )
    logger.warning("%s: no %s_online.txt; using every scene under %s/", root, phase, GLOBAL_DIR)
    return [p.stem for p in pkls]


def read_scene(root: Path, scene: str, phase: str) -> tuple[dict[str, np.ndarray], list[dict]]:
    """``(scene arrays, frames)`` of one scene: the scene grid, its labels, and each frame with its observed mask."""
    pkl = root / GLOBAL_DIR / f"{scene}.pkl"
    data = read_pickle(pkl)
    shape = tuple(int(s) for s in need(data, "scene_dim", pkl))
    labels = np.asarray(need(data, "global_labels", pkl), dtype=np.uint8)
    pts = np.asarray(need(data, "global_pts", pkl), dtype=np.float64)
    if labels.shape != shape or pts.shape != (*shape, 3):
        raise DatasetError(
            f"{pkl}: global_labels {labels.shape} / global_pts {pts.shape} do not match scene_dim {shape}"
        )
    origin = pts.reshape(-1, 3).min(axis=0)
    grid = VoxelGridSpec(origin, VOXEL_SIZE, shape)  # type: ignore[arg-type]
    paths = [Path(p) for p in need(data, "valid_img_paths", pkl)]
    frames_idx = sorted((p.stem for p in paths), key=int)
    frames = []
    for frame in frames_idx:
        arrays = read_frame(root, scene, frame)
        stream = root / STREAM_DIR / phase / f"{scene}_{frame}_new.pkl"
        local = read_pickle(stream)
        arrays["local_labels"] = swap_xy(np.asarray(need(local, "local_label", stream), dtype=np.uint8))
        mask = np.asarray(need(local, "mask_in_global", stream)).astype(bool)
        if mask.shape != shape:
            raise DatasetError(f"{stream}: mask_in_global has shape {mask.shape}, the scene {shape}")
        arrays["observed_bits"] = np.packbits(mask.reshape(-1))
        frames.append(arrays)
    scene_arrays = {
        "scene_grid_to_world": grid.grid_to_world,
        "scene_shape": np.asarray(shape),
        "scene_labels": labels,
    }
    return scene_arrays, frames


def read_embodiedocc(root: Path, phase: str) -> Iterator[tuple[str, dict[str, np.ndarray], list[dict]]]:
    """``(scene, scene arrays, frames)`` of every listed scene."""
    for scene in scene_list(root, phase):
        scene_arrays, frames = read_scene(root, scene, phase)
        yield scene, scene_arrays, frames
