"""Occ-ScanNet (ISO): one pickle per frame, ``gathered_data/<scene>/<frame>.pkl``, images in ``posed_images/``.

A frame's pickle holds ``img`` (the image's path, relative to the data root here), ``depth_gt``
(``[H, W]`` float32 metres; the 16-bit millimetre PNG beside the image holds the same), ``cam_pose``
(4 x 4 camera to world), ``intrinsic`` (3 x 3, OpenCV), ``voxel_origin`` (world corner of the 60 x 60
x 36 world-aligned grid) and ``target_1_4`` (its labels, axes 0 and 1 swapped). Split lists are
``<phase>.txt`` files of ``<scene>/<frame>`` lines. The layout conventions are in
:mod:`perception.data.paper.layout_io`. As an extra the exporter writes the rendered class ids as
``<frame>_labels.png`` beside the image (the oracle baseline reads them; readers of the paper's
data ignore the file, and a real Occ-ScanNet has none: they are 255 then).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gpocc_env.core.classes import IGNORE
from gpocc_env.core.grid import LOCAL_GRID_SHAPE, VOXEL_SIZE, VoxelGridSpec
from perception.data.paper.layout_io import (
    decode_image,
    encode_jpeg,
    intrinsics_from_file,
    intrinsics_to_file,
    need,
    read_depth_png,
    read_pickle,
    swap_xy,
    write_depth_png,
    write_pickle,
)
from perception.data.paper.world_aligned import frustum_bits
from perception.data.shards import DatasetError

logger = logging.getLogger(__name__)

FRAMES_DIR = "gathered_data"
IMAGES_DIR = "posed_images"


def frame_name(index: int) -> str:
    return f"{index:05d}"


def image_path(root: Path, scene: str, frame: str) -> Path:
    return root / IMAGES_DIR / scene / f"{frame}.jpg"


def write_frame_files(root: Path, scene: str, frame: str, original: dict, paper: dict, i: int) -> None:
    """The image, depth PNG, labels extra and the frame pickle of frame ``i`` of a sequence.

    ``original``: our arrays (the RGB is encoded from them); ``paper``: the same after
    :func:`~perception.data.paper.world_aligned.paper_sequence` (grids, labels, quantised depth).
    """
    from PIL import Image

    img = image_path(root, scene, frame)
    img.parent.mkdir(parents=True, exist_ok=True)
    img.write_bytes(encode_jpeg(original["rgb"][i]))
    write_depth_png(img.with_suffix(".png"), original["depth"][i])
    Image.fromarray(np.asarray(original["labels"][i], dtype=np.uint8)).save(
        img.with_name(f"{frame}_labels.png")
    )
    g2w = np.asarray(paper["local_grid_to_world"][i], dtype=np.float64)
    write_pickle(
        root / FRAMES_DIR / scene / f"{frame}.pkl",
        {
            "img": str(img.relative_to(root)),
            "depth_gt": np.asarray(paper["depth"][i], dtype=np.float32),
            "cam_pose": np.asarray(paper["cam_to_world"][i], dtype=np.float64),
            "intrinsic": intrinsics_to_file(paper["intrinsics"][i]),
            "voxel_origin": g2w[:3, 3].copy(),
            "target_1_4": swap_xy(paper["local_labels"][i]),
        },
    )


def read_frame(root: Path, scene: str, frame: str) -> dict[str, np.ndarray]:
    """One frame of an Occ-ScanNet folder as our per-frame arrays (``rgb``, ``depth``, ``labels``, ...)."""
    pkl = root / FRAMES_DIR / scene / f"{frame}.pkl"
    data = read_pickle(pkl)
    img = _resolve_image(root, scene, frame, data.get("img"))
    rgb = decode_image(img)
    if "depth_gt" in data:
        depth = np.asarray(data["depth_gt"], dtype=np.float32)
    else:
        depth = read_depth_png(img.with_suffix(".png"))
    h, w = depth.shape
    if rgb.shape[:2] != (h, w):
        raise DatasetError(f"{pkl}: image {img} is {rgb.shape[1]}x{rgb.shape[0]} but the depth is {w}x{h}")
    labels_png = img.with_name(f"{frame}_labels.png")
    labels = decode_labels(labels_png, (h, w))
    target = np.asarray(need(data, "target_1_4", pkl), dtype=np.uint8)
    if target.shape != (LOCAL_GRID_SHAPE[1], LOCAL_GRID_SHAPE[0], LOCAL_GRID_SHAPE[2]):
        raise DatasetError(f"{pkl}: target_1_4 has shape {target.shape}, expected (60, 60, 36)")
    origin = np.asarray(need(data, "voxel_origin", pkl), dtype=np.float64).reshape(3)
    grid = VoxelGridSpec(origin, VOXEL_SIZE, LOCAL_GRID_SHAPE)
    pose = np.asarray(need(data, "cam_pose", pkl), dtype=np.float64).reshape(4, 4)
    k = intrinsics_from_file(need(data, "intrinsic", pkl))
    return {
        "rgb": rgb,
        "depth": depth,
        "labels": labels,
        "intrinsics": k.astype(np.float32),
        "cam_to_world": pose.astype(np.float32),
        "local_grid_to_world": grid.grid_to_world,
        "local_labels": swap_xy(target),
        "frustum_bits": frustum_bits(grid, k, pose, h, w),
    }


def decode_labels(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """``[H, W]`` uint8 rendered class ids from the exporter's labels PNG, or 255 when there is none."""
    if not path.is_file():
        return np.full(shape, IGNORE, dtype=np.uint8)
    from PIL import Image

    with Image.open(path) as img:
        return np.asarray(img, dtype=np.uint8)


def _resolve_image(root: Path, scene: str, frame: str, stored: object) -> Path:
    """The frame's image: the pickle's ``img`` (absolute, or relative to the root), else ``posed_images/<scene>/<frame>.jpg``."""
    candidates = []
    if isinstance(stored, str) and stored:
        p = Path(stored)
        candidates += [p, root / p, root / IMAGES_DIR / p.parent.name / p.name]
    candidates.append(image_path(root, scene, frame))
    for c in candidates:
        if c.is_file():
            return c
    raise DatasetError(
        f"{root}: the image of {scene}/{frame} is missing (looked at {[str(c) for c in candidates]})"
    )


def split_frames(root: Path, phase: str) -> list[tuple[str, str]]:
    """``[(scene, frame)]`` of ``<phase>.txt`` (every frame pickle when there is no list), in file order."""
    listing = root / f"{phase}.txt"
    if listing.is_file():
        out = []
        for line in listing.read_text().splitlines():
            scene, _, frame = line.strip().partition("/")
            if scene and frame:
                out.append((scene, Path(frame).stem))
        return out
    pkls = sorted((root / FRAMES_DIR).glob("*/*.pkl"))
    if not pkls:
        raise DatasetError(
            f"{root}: no {phase}.txt and no {FRAMES_DIR}/<scene>/<frame>.pkl: not an Occ-ScanNet folder"
        )
    logger.warning("%s: no %s.txt; using every frame under %s/", root, phase, FRAMES_DIR)
    return [(p.parent.name, p.stem) for p in pkls]


def read_occscannet(root: Path, phase: str, frames_per_sequence: int) -> Iterator[tuple[str, list[dict]]]:
    """``(scene, frames)`` chunks of ``frames_per_sequence`` consecutive listed frames of each scene
    (a scene's last, shorter chunk is dropped, with a warning)."""
    by_scene: dict[str, list[str]] = {}
    for scene, frame in split_frames(root, phase):
        by_scene.setdefault(scene, []).append(frame)
    dropped = 0
    for scene, frames in by_scene.items():
        usable = len(frames) - len(frames) % frames_per_sequence
        dropped += len(frames) - usable
        for start in range(0, usable, frames_per_sequence):
            chunk = frames[start : start + frames_per_sequence]
            yield f"{scene}@{chunk[0]}", [read_frame(root, scene, f) for f in chunk]
    if dropped:
        logger.warning(
            "%s: %d frames left over after sequences of %d were dropped", root, dropped, frames_per_sequence
        )
