"""Closed primitive shapes (boxes, cylinders, spheres) as light geometry, and placement helpers.

The generator handles thousands of small shapes, so it works on :class:`Geom` (plain vertex / face
arrays plus a colour or texture) and builds one ``trimesh.Trimesh`` per part only at the end:
constructing and transforming trimesh objects costs far more than the arithmetic. Every primitive
is watertight so the voxelizer can fill ``solid`` parts. Coordinates are metres (z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import trimesh
from PIL import Image


@dataclass(frozen=True)
class Texture:
    """A texture tile and the per-vertex UVs (``[V, 2]``, in tiles: the tile repeats)."""

    image: Image.Image
    uv: np.ndarray


@dataclass(frozen=True)
class Geom:
    """A closed triangle mesh: ``[V, 3]`` float64 vertices, ``[F, 3]`` int64 faces, and either a
    ``[4]`` uint8 RGBA colour for all vertices or a :class:`Texture`."""

    vertices: np.ndarray
    faces: np.ndarray
    color: np.ndarray | None = None
    texture: Texture | None = None

    @property
    def bounds(self) -> np.ndarray:
        """``[2, 3]`` min / max corner."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def transformed(self, transform: np.ndarray) -> Geom:
        """A copy moved by the ``[4, 4]`` rigid ``transform`` (the texture's UVs move with it)."""
        vertices = self.vertices @ transform[:3, :3].T + transform[:3, 3]
        return Geom(vertices, self.faces, self.color, self.texture)

    def to_trimesh(self) -> trimesh.Trimesh:
        """The trimesh mesh, with vertex colours or a ``TextureVisuals``.

        Vertices are rounded to float32 (glTF's storage type) so that a saved and re-loaded scene is
        identical to the generated one.
        """
        vertices = self.vertices.astype(np.float32).astype(np.float64)
        mesh = trimesh.Trimesh(vertices=vertices, faces=self.faces, process=False)
        if self.texture is not None:
            material = trimesh.visual.material.SimpleMaterial(image=self.texture.image)
            uv = self.texture.uv.astype(np.float32).astype(np.float64)
            mesh.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
        elif self.color is not None:
            colors = np.tile(np.asarray(self.color, dtype=np.uint8).reshape(1, 4), (len(self.vertices), 1))
            mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=colors)
        return mesh


@cache
def _template(kind: str, sections: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Unit shapes: box of side 1, cylinder of radius 1 and height 1, icosphere of radius 1; centred."""
    if kind == "box":
        mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    else:
        mesh = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    vertices = np.asarray(mesh.vertices, dtype=np.float64).copy()
    faces = np.asarray(mesh.faces, dtype=np.int64).copy()
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return vertices, faces


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> Geom:
    """Axis-aligned closed box between two corners.

    Args:
        lo: ``[3]`` minimum corner.
        hi: ``[3]`` maximum corner; every component must exceed ``lo``'s.
    """
    lo_a = np.asarray(lo, dtype=np.float64)
    hi_a = np.asarray(hi, dtype=np.float64)
    if np.any(hi_a - lo_a <= 0):
        raise ValueError(f"box: hi {hi_a} must exceed lo {lo_a} on every axis")
    vertices, faces = _template("box")
    # Template corners are at +-0.5: map them onto lo / hi exactly (no rounding in the corners).
    return Geom(np.where(vertices > 0, hi_a, lo_a), faces)


def box_at(center_xy: tuple[float, float], size: tuple[float, float, float], z0: float) -> Geom:
    """Box of ``size`` (x, y, z) centred at ``center_xy`` whose bottom is at height ``z0``."""
    cx, cy = center_xy
    sx, sy, sz = size
    return box((cx - sx / 2, cy - sy / 2, z0), (cx + sx / 2, cy + sy / 2, z0 + sz))


def cylinder(center_xy: tuple[float, float], radius: float, z0: float, z1: float, sections: int = 12) -> Geom:
    """Closed vertical cylinder from height ``z0`` to ``z1`` (``sections`` segments around)."""
    if radius <= 0 or z1 <= z0:
        raise ValueError(f"cylinder: need radius > 0 and z1 > z0, got r={radius}, z0={z0}, z1={z1}")
    vertices, faces = _template("cylinder", sections)
    scaled = vertices * np.array([radius, radius, z1 - z0]) + np.array(
        [center_xy[0], center_xy[1], (z0 + z1) / 2]
    )
    return Geom(scaled, faces)


def sphere(center: tuple[float, float, float], radius: float, squash_z: float = 1.0) -> Geom:
    """Closed 80-face sphere (optionally flattened along z by ``squash_z``)."""
    vertices, faces = _template("sphere")
    return Geom(vertices * np.array([radius, radius, radius * squash_z]) + np.asarray(center, float), faces)


def yaw_transform(yaw: float, translation: tuple[float, float, float]) -> np.ndarray:
    """``[4, 4]`` rigid transform: rotate about +z by ``yaw`` radians, then translate.

    Quarter turns are snapped to exact cosines / sines (0, +-1) so that placed geometry stays
    bit-identical across platforms and axis-aligned footprints stay exactly axis-aligned.
    """
    quarter = yaw / (math.pi / 2)
    if abs(quarter - round(quarter)) < 1e-9:
        c, s = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][round(quarter) % 4]
    else:
        c, s = math.cos(yaw), math.sin(yaw)
    transform = np.eye(4)
    transform[:2, :2] = [[c, -s], [s, c]]
    transform[:3, 3] = translation
    return transform


def rotated_footprint(width: float, depth: float, yaw: float) -> tuple[float, float]:
    """World x / y extents of a ``width`` x ``depth`` footprint turned by a multiple of 90 degrees."""
    quarter = round(yaw / (math.pi / 2)) % 2
    return (depth, width) if quarter == 1 else (width, depth)
