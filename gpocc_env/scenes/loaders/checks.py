"""Checks of a loaded scene that catch the common mistakes with files made elsewhere.

- Truncated files (:func:`check_not_truncated`): a GLB whose header length differs from the file
  size, an OBJ cut in the middle of a line or whose faces name vertices it does not have (a cut
  download that trimesh loads silently, walls and ceiling missing). PLY files are checked by
  :mod:`~gpocc_env.scenes.loaders.ply_reader` against their header's counts.
- Sizes that no indoor scene has (:func:`check_plausible_size`): the message names the unit the
  file is most likely in (a 730 m room is centimetres read with ``unit_scale=100``...).
- The up axis (:func:`up_axis_problem`): the floor must face up and lie in the lower part of the
  scene; otherwise the message suggests the other axis.
- Missing structure (:func:`warn_missing_structure`): one warning naming whichever of floor,
  walls and ceiling the scene lacks (its ground truth and navigation are then incomplete).
"""

from __future__ import annotations

import logging
import math
import struct
import warnings
from pathlib import Path

import numpy as np

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)

# No indoor scene (a room to a large house) is wider than 60 m or taller than 30 m (several storeys);
# one under 0.5 m in every direction is a file in the wrong unit too (a room in metres read as centimetres).
PLAUSIBLE_SIDE_M = (0.5, 60.0)
PLAUSIBLE_HEIGHT_M = (0.5, 30.0)
_UNITS = (
    ("millimetres", 0.001),
    ("centimetres", 0.01),
    ("inches", 0.0254),
    ("feet", 0.3048),
    ("metres", 1.0),
)
_TYPICAL_HEIGHT_M = 2.7


def check_not_truncated(path: Path) -> None:
    """Raise :class:`SceneLoadError` (``"unreadable"``) if ``path`` (GLB / OBJ) is visibly truncated."""
    suffix = path.suffix.lower()
    size = path.stat().st_size
    if suffix == ".glb":
        with open(path, "rb") as f:
            head = f.read(12)
        if len(head) == 12 and head[:4] == b"glTF":
            length = struct.unpack("<I", head[8:12])[0]
            if length > size:
                raise SceneLoadError(
                    f"{path}: the file is truncated (its header announces {length} bytes, the file has {size}); "
                    "download or export it again",
                    "unreadable",
                )
    elif suffix == ".obj":
        _check_obj(path, size)


def _check_obj(path: Path, size: int) -> None:
    with open(path, "rb") as f:
        data = f.read()
    if size and not data.rstrip(b" \t").endswith((b"\n", b"\r")) and not data.endswith(b"\x1a"):
        last = data.rsplit(b"\n", 1)[-1][:60].decode("latin-1", "replace")
        if last.split(maxsplit=1)[:1] in (["v"], ["vn"], ["vt"], ["f"]):
            raise SceneLoadError(
                f"{path}: the file is truncated (it ends in the middle of the line {last!r}); "
                "download or export it again",
                "unreadable",
            )
    n_vertices, max_index = 0, 0
    for line in data.splitlines():
        if line.startswith(b"v "):
            n_vertices += 1
        elif line.startswith(b"f "):
            for word in line.split()[1:]:
                index = int(word.split(b"/")[0] or 0)
                if index > max_index:
                    max_index = index
    if max_index > n_vertices:
        raise SceneLoadError(
            f"{path}: faces refer to vertex {max_index} but the file has {n_vertices} vertices "
            "(truncated or damaged file); download or export it again",
            "unreadable",
        )


def likely_unit(height_m: float, unit_scale: float) -> tuple[str, float]:
    """The unit (name, metres per unit) that would make a scene ``height_m`` tall closest to a storey.

    ``height_m`` is the height at the current ``unit_scale``; the answer is a unit of the raw file.
    """
    raw = height_m / unit_scale
    name, scale = min(_UNITS, key=lambda u: abs(math.log(max(raw * u[1], 1e-12) / _TYPICAL_HEIGHT_M)))
    return name, scale


def check_plausible_size(bounds: np.ndarray, path: Path, unit_scale: float) -> None:
    """Refuse bounds (``[2, 3]`` world, metres) no indoor scene has, naming the file's likely unit.

    Raises:
        SceneLoadError: ``reason="implausible"``.
    """
    side = bounds[1] - bounds[0]
    widest, height = float(max(side[0], side[1])), float(side[2])
    too_big = widest > PLAUSIBLE_SIDE_M[1] or height > PLAUSIBLE_HEIGHT_M[1]
    too_small = widest < PLAUSIBLE_SIDE_M[0] and height < PLAUSIBLE_HEIGHT_M[0]
    if not (too_big or too_small):
        return
    unit, scale = likely_unit(max(height, 1e-9) if height > 0 else widest, unit_scale)
    advice = (
        f"the file is probably in {unit}: pass unit_scale={scale:g}"
        if not math.isclose(scale, unit_scale)
        else "check the file's unit and up axis"
    )
    raise SceneLoadError(
        f"{path}: a scene {widest:.3g} m across and {height:.3g} m tall (unit_scale={unit_scale:g}) is not an "
        f"indoor scene: a stray vertex, or {advice} (scene_options={{'unit_scale': {scale:g}}})",
        "implausible",
    )


def floor_facing(scene: SemanticScene) -> tuple[float, float] | None:
    """``(horizontal share of the floor's area, floor height as a fraction of the scene's height)``, or None.

    Horizontal means ``|n_z| > 0.9`` on either side: a floor slab's top and bottom both count, and a
    scan's winding is not trusted.
    """
    floors = [p.mesh for p in scene.parts if p.class_id == ClassId.FLOOR]
    if not floors:
        return None
    area = np.concatenate([m.area_faces for m in floors])
    if area.sum() <= 0:
        return None
    nz = np.concatenate([m.face_normals[:, 2] for m in floors])
    z = np.concatenate([m.triangles_center[:, 2] for m in floors])
    lo, hi = scene.bounds[:, 2]
    fraction = (float((z * area).sum() / area.sum()) - lo) / max(hi - lo, 1e-9)
    return float(area[np.abs(nz) > 0.9].sum() / area.sum()), float(fraction)


def up_axis_problem(scene: SemanticScene, up_axis: str) -> str | None:
    """Why ``scene`` (loaded with ``up_axis``) looks upside down or on its side, or None when it looks right."""
    facing = floor_facing(scene)
    if facing is None:
        return None
    horizontal, fraction = facing
    other = "y" if up_axis == "z" else "z"
    if horizontal < 0.5:
        what = f"its floor stands vertical (only {horizontal:.0%} of the floor's area is horizontal)"
    elif fraction > 0.6:
        what = f"its floor lies at {fraction:.0%} of the scene's height (the top)"
    else:
        return None
    return (
        f"read with up axis {up_axis!r}, {what}: the file's up axis is probably {other!r}; pass "
        f"up_axis={other!r} or up_axis='auto' (scene_options={{'up_axis': 'auto'}})"
    )


_WARNED: set[str] = set()


def warn_missing_structure(scene: SemanticScene, path: Path) -> list[str]:
    """Warn once per file about whichever of floor, walls and ceiling ``scene`` lacks; returns them."""
    present = scene.class_ids()
    missing = [
        name
        for name, cid in (("floor", ClassId.FLOOR), ("walls", ClassId.WALL), ("ceiling", ClassId.CEILING))
        if int(cid) not in present
    ]
    key = str(Path(path).resolve())
    if missing and key not in _WARNED:
        _WARNED.add(key)
        message = (
            f"{path}: the scene has no {' / '.join(missing)} geometry: its ground truth lacks those classes"
            + (" and the navigable floor is its xy bounds" if "floor" in missing else "")
            + "; check the labels (or the file is incomplete)"
        )
        logger.warning(message)
        warnings.warn(message, UserWarning, stacklevel=3)
    return missing
