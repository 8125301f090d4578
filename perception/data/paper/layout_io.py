"""File-level helpers of the paper's data layouts: pickles, JPEG / PNG images, millimetre depth PNGs.

Conventions shared by Occ-ScanNet (ISO) and EmbodiedOcc-ScanNet, checked against the EmbodiedOcc
loader (``dataset/dataset_scannet_online_occ.py`` of the EmbodiedOcc repository); our side of each
convention is in docs/architecture.md §3:

- labels: 0 empty, 1..11 our classes (the same ids), 255 unknown;
- per-frame labels (``target_1_4``, ``local_label``) are stored with axes 0 and 1 swapped: the
  array is indexed ``[y, x, z]`` of the world-aligned grid; the loaders ``np.transpose(1, 0, 2)`` it;
- ``voxel_origin`` is the world position of the grid's minimum corner; voxel ``(i, j, k)`` spans
  ``voxel_origin + [i, i + 1) * 0.08`` (and likewise in y, z);
- intrinsics: OpenCV, a pixel's centre at integer coordinates; ours put it at ``u + 0.5`` (docs/architecture.md),
  so ``cx_file = cx_ours - 0.5`` (and ``cy``);
- depth: 16-bit PNG in millimetres beside the image (``<idx>.jpg`` -> ``<idx>.png``), 0 = no depth.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from perception.data.shards import DatasetError

VOXEL_SIZE_M = 0.08
JPEG_QUALITY = 95
PIXEL_CENTRE_SHIFT = 0.5  # ours - OpenCV's


def swap_xy(labels: np.ndarray) -> np.ndarray:  # [A, B, Z] -> [B, A, Z]
    """Axes 0 and 1 swapped (the stored order of the per-frame labels <-> x, y)."""
    return np.ascontiguousarray(np.transpose(labels, (1, 0, 2)))


def intrinsics_to_file(k: np.ndarray) -> np.ndarray:  # [3, 3] ours -> [3, 3] OpenCV
    out = np.asarray(k, dtype=np.float64).copy()
    out[0, 2] -= PIXEL_CENTRE_SHIFT
    out[1, 2] -= PIXEL_CENTRE_SHIFT
    return out


def intrinsics_from_file(k: np.ndarray) -> np.ndarray:  # [3, 3] or [4, 4] OpenCV -> [3, 3] ours
    out = np.asarray(k, dtype=np.float64)[:3, :3].copy()
    out[0, 2] += PIXEL_CENTRE_SHIFT
    out[1, 2] += PIXEL_CENTRE_SHIFT
    return out


def write_pickle(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        pickle.dump(data, f, protocol=4)


def read_pickle(path: Path) -> dict[str, Any]:
    """A layout's pickle (these data sets are pickles: only open files you trust)."""
    if not path.is_file():
        raise DatasetError(f"{path} is missing (the layout needs it)")
    try:
        with open(path, "rb") as f:
            data = pickle.load(f)
    except Exception as err:  # truncated or not a pickle
        raise DatasetError(f"{path} is not a readable pickle ({type(err).__name__}: {err})") from err
    if not isinstance(data, dict):
        raise DatasetError(f"{path} holds a {type(data).__name__}, not the dict of the layout")
    return data


def need(data: dict[str, Any], key: str, path: Path) -> Any:
    if key not in data:
        raise DatasetError(f"{path}: has no key {key!r} (keys: {sorted(data)})")
    return data[key]


def encode_jpeg(rgb: np.ndarray) -> bytes:  # [H, W, 3] uint8
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=JPEG_QUALITY, subsampling=0)
    return buf.getvalue()


def decode_image(data: bytes | Path) -> np.ndarray:
    """``[H, W, 3]`` uint8 RGB of a JPEG / PNG (bytes or a path)."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data) if isinstance(data, bytes) else data) as img:
            return np.asarray(img.convert("RGB"))
    except Exception as err:
        raise DatasetError(
            f"cannot read the image {data if isinstance(data, Path) else '<bytes>'}: {err}"
        ) from err


def jpeg_roundtrip(rgb: np.ndarray) -> np.ndarray:  # [H, W, 3] uint8
    """What a reader of the layout gets back for ``rgb`` (the layout stores JPEG)."""
    return decode_image(encode_jpeg(rgb))


def depth_to_mm(depth: np.ndarray) -> np.ndarray:  # [H, W] metres -> [H, W] uint16 mm
    mm = np.rint(np.asarray(depth, dtype=np.float64) * 1000.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def write_depth_png(path: Path, depth: np.ndarray) -> None:  # depth: [H, W] metres
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(depth_to_mm(depth)).save(path)


def read_depth_png(path: Path) -> np.ndarray:
    """``[H, W]`` float32 metres from a 16-bit millimetre PNG."""
    from PIL import Image

    if not path.is_file():
        raise DatasetError(f"{path} is missing (the depth PNG beside the image)")
    with Image.open(path) as img:
        return (np.asarray(img, dtype=np.float64) / 1000.0).astype(np.float32)
