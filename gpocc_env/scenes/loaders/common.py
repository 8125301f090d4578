"""Shared steps of the file loaders: options, axis / unit conversion, the floor region, errors."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from gpocc_env.core.classes import ClassId
from gpocc_env.core.config import StrictConfig
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.scene import ScenePart

logger = logging.getLogger(__name__)

UpAxis = Literal["z", "y"]

# y-up -> z-up: (x, y, z) -> (x, -z, y), the inverse of what io.py writes.
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_MIN_FLOOR_AREA = 0.25  # m^2: smaller floor pieces (specks in scans) do not make a floor polygon


@dataclass(frozen=True)
class AxisOptions(StrictConfig):
    """How a file's coordinates become the world frame (z up, metres).

    Attributes:
        up_axis: The file's up axis; ``"y"`` is rotated to z up (x stays, y -> z, z -> -y).
        unit_scale: Metres per file unit (0.01 for centimetres, 0.0254 for inches).
    """

    up_axis: UpAxis
    unit_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.up_axis not in ("z", "y"):
            raise ValueError(f"up_axis must be 'z' or 'y', got {self.up_axis!r}")
        if not (np.isfinite(self.unit_scale) and self.unit_scale > 0):
            raise ValueError(
                f"unit_scale must be a positive number of metres per unit, got {self.unit_scale!r}"
            )

    def to_world(self, vertices: np.ndarray) -> np.ndarray:
        """``[N, 3]`` file coordinates -> ``[N, 3]`` world (z up, metres)."""
        v = np.asarray(vertices, dtype=np.float64)
        if self.up_axis == "y":
            v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
        return v * self.unit_scale


def check_file(path: str | Path, suffixes: tuple[str, ...]) -> Path:
    """The path, checked to exist and to have one of ``suffixes``."""
    path = Path(path)
    if not path.is_file():
        raise SceneLoadError(f"{path}: file not found", "missing")
    if path.suffix.lower() not in suffixes:
        raise SceneLoadError(
            f"{path}: unsupported file type {path.suffix!r}; supported: {', '.join(suffixes)}", "unsupported"
        )
    return path


def kind_for(class_id: int, mesh: trimesh.Trimesh) -> Literal["solid", "shell"]:
    """Structure (ceiling, floor, wall, window) and open meshes are shells; closed furniture is solid.

    The voxelizer fills ``solid`` parts, which needs a closed surface: a scanned or open mesh is
    voxelized as a surface instead of being filled wrongly.
    """
    if class_id in (ClassId.CEILING, ClassId.FLOOR, ClassId.WALL, ClassId.WINDOW):
        return "shell"
    return "solid" if mesh.is_watertight else "shell"


def floor_region(parts: list[ScenePart], path: Path) -> tuple[list[np.ndarray], float]:
    """Floor polygons and height of a loaded scene.

    Each connected piece of floor-class geometry of at least 0.25 m^2 gives the 2D convex hull of its
    vertices (counter-clockwise): simple and robust for scans, an over-estimate for L-shaped rooms
    (the agent's collision check still stops it at walls). ``floor_z`` is the area-weighted median
    height of the upward-facing floor triangles. Without floor geometry the scene's xy bounds and
    lowest point are used, with a warning.
    """
    floors = [p.mesh for p in parts if p.class_id == ClassId.FLOOR]
    polygons: list[np.ndarray] = []
    heights, weights = [], []
    for mesh in floors:
        up = mesh.face_normals[:, 2] > 0.5
        if up.any():
            heights.append(mesh.triangles_center[up, 2])
            weights.append(mesh.area_faces[up])
        for piece in mesh.split(only_watertight=False) if len(mesh.faces) < 200_000 else [mesh]:
            xy = np.asarray(piece.vertices)[:, :2]
            try:
                hull = ConvexHull(xy)
            except (QhullError, ValueError):
                continue
            if hull.volume >= _MIN_FLOOR_AREA:  # a 2D hull's "volume" is its area
                polygons.append(xy[hull.vertices])  # scipy orders 2D hull vertices counter-clockwise
    if heights:
        h, w = np.concatenate(heights), np.concatenate(weights)
        order = np.argsort(h)
        cumulative = np.cumsum(w[order])
        floor_z = float(h[order][np.searchsorted(cumulative, cumulative[-1] / 2)])
    else:
        floor_z = float(min(p.mesh.bounds[0, 2] for p in parts))
    if not polygons:
        lo = np.min([p.mesh.bounds[0] for p in parts], axis=0)
        hi = np.max([p.mesh.bounds[1] for p in parts], axis=0)
        polygons = [np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])]
        logger.warning("%s: no floor geometry found; the navigable region is the scene's xy bounds", path)
    return polygons, floor_z
