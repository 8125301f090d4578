"""Building blocks of the hand-built foreign rooms: prisms, wall segments with openings, colours.

Everything is made of trimesh primitives in the world frame (z up, metres), in a style the
procedural generator never produces: walls that are not axis-aligned, convex polygonal rooms,
round and capsule furniture, plain untextured colours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from gpocc_env.scenes.scene import PartKind, ScenePart


def colored(mesh: trimesh.Trimesh, rgb: tuple[int, int, int]) -> trimesh.Trimesh:
    """``mesh`` with every vertex coloured ``rgb`` (opaque)."""
    rgba = np.array([*rgb, 255], dtype=np.uint8)
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile(rgba, (len(mesh.vertices), 1)))
    return mesh


def prism(polygon: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:  # polygon: [M, 2] convex, ccw
    """A closed, outward-wound prism over a convex counter-clockwise ``polygon`` from ``z0`` to ``z1``."""
    p = np.asarray(polygon, dtype=np.float64)
    m = len(p)
    vertices = np.concatenate([np.c_[p, np.full(m, z0)], np.c_[p, np.full(m, z1)]])
    faces = []
    for i in range(1, m - 1):
        faces.append([0, i + 1, i])  # bottom, facing down
        faces.append([m, m + i, m + i + 1])  # top, facing up
    for i in range(m):
        j = (i + 1) % m
        faces += [[i, j, m + j], [i, m + j, m + i]]
    return trimesh.Trimesh(vertices=vertices, faces=np.asarray(faces), process=False)


def box(
    center: tuple[float, float, float], size: tuple[float, float, float], yaw: float = 0.0
) -> trimesh.Trimesh:
    """A box of ``size`` centred at ``center``, turned by ``yaw`` radians about z."""
    mesh = trimesh.creation.box(extents=size)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
    mesh.apply_translation(center)
    return mesh


def cylinder(
    xy: tuple[float, float], radius: float, z0: float, z1: float, sections: int = 20
) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius, height=z1 - z0, sections=sections)
    mesh.apply_translation([xy[0], xy[1], (z0 + z1) / 2])
    return mesh


def capsule_x(
    center: tuple[float, float, float], length: float, radius: float, yaw: float = 0.0
) -> trimesh.Trimesh:
    """A capsule of total ``length`` along the (yawed) x axis."""
    mesh = trimesh.creation.capsule(height=max(length - 2 * radius, 1e-3), radius=radius, count=[10, 10])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    mesh.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
    mesh.apply_translation(center)
    return mesh


def sphere(center: tuple[float, float, float], radius: float) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    mesh.apply_translation(center)
    return mesh


def regular_polygon(center: tuple[float, float], radius: float, sides: int, phase: float = 0.0) -> np.ndarray:
    """``[sides, 2]`` counter-clockwise vertices of a regular polygon (circumradius ``radius``)."""
    a = phase + 2 * math.pi * np.arange(sides) / sides
    return np.c_[center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)]


def rotated_rectangle(center: tuple[float, float], width: float, depth: float, yaw: float) -> np.ndarray:
    """``[4, 2]`` counter-clockwise corners of a ``width`` x ``depth`` rectangle turned by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array(
        [[-width / 2, -depth / 2], [width / 2, -depth / 2], [width / 2, depth / 2], [-width / 2, depth / 2]]
    )
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(center)


@dataclass(frozen=True)
class Opening:
    """A hole in a wall segment: ``u0..u1`` metres along it, ``z0..z1`` above the floor.

    ``window`` fills it with a pane of class window; otherwise it is a door (left open).
    """

    u0: float
    u1: float
    z0: float
    z1: float
    window: bool = True


def wall_segment(
    a: np.ndarray,  # [2] world xy start
    b: np.ndarray,  # [2] world xy end
    height: float,
    thickness: float,
    openings: tuple[Opening, ...] = (),
) -> tuple[list[trimesh.Trimesh], list[trimesh.Trimesh]]:
    """A straight wall from ``a`` to ``b`` with holes: ``(wall boxes, window panes)``, world frame."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    yaw = math.atan2(b[1] - a[1], b[0] - a[0])
    direction = (b - a) / length

    def piece(u0: float, u1: float, z0: float, z1: float, t: float) -> trimesh.Trimesh:
        mid = a + direction * (u0 + u1) / 2
        return box((mid[0], mid[1], (z0 + z1) / 2), (u1 - u0, t, z1 - z0), yaw)

    walls, panes = [], []
    u = 0.0
    for o in sorted(openings, key=lambda o: o.u0):
        if o.u0 > u:
            walls.append(piece(u, o.u0, 0.0, height, thickness))
        if o.z0 > 0:
            walls.append(piece(o.u0, o.u1, 0.0, o.z0, thickness))
        if o.z1 < height:
            walls.append(piece(o.u0, o.u1, o.z1, height, thickness))
        if o.window:
            panes.append(piece(o.u0, o.u1, o.z0, o.z1, thickness * 0.4))
        u = o.u1
    if u < length:
        walls.append(piece(u, length, 0.0, height, thickness))
    return walls, panes


@dataclass
class RoomBuilder:
    """Collects labelled parts; each :meth:`add` is one instance."""

    parts: list[ScenePart] = field(default_factory=list)
    next_instance: int = 1

    def add(
        self,
        name: str,
        class_id: int,
        kind: PartKind,
        meshes: list[trimesh.Trimesh],
        rgb: tuple[int, int, int],
    ) -> None:
        for k, mesh in enumerate(meshes):
            self.parts.append(
                ScenePart(colored(mesh, rgb), class_id, self.next_instance, kind, f"{name}/{k}")
            )
        self.next_instance += 1
