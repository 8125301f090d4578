"""A small analytic furnished room built from boxes: known geometry for tests, benchmarks and demos.

Used where the procedural generator is not wanted (tests need answers known in closed form) or not
available. Every part is an axis-aligned box (watertight) except the textured floor quad.
"""

from __future__ import annotations

import numpy as np
import trimesh
from PIL import Image

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.scene import PartKind, ScenePart, SemanticScene


def box_part(
    lo: tuple[float, float, float],
    hi: tuple[float, float, float],
    class_id: int,
    instance_id: int,
    kind: PartKind,
    rgb: tuple[int, int, int] = (180, 180, 180),
    name: str = "",
) -> ScenePart:
    """An axis-aligned box part spanning ``lo``..``hi`` (world, metres) with one face colour."""
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if np.any(hi_a <= lo_a):
        raise ValueError(f"box_part {name!r}: hi {hi} must exceed lo {lo} on every axis")
    mesh = trimesh.creation.box(bounds=np.stack([lo_a, hi_a]))
    mesh.visual.face_colors = np.array([*rgb, 255], dtype=np.uint8)
    return ScenePart(mesh=mesh, class_id=int(class_id), instance_id=instance_id, kind=kind, name=name)


def textured_quad_part(
    lo: tuple[float, float],
    hi: tuple[float, float],
    z: float,
    class_id: int,
    instance_id: int,
    tile: float = 0.5,
    name: str = "",
) -> ScenePart:
    """A horizontal quad at height ``z`` over ``lo``..``hi`` (xy) with a tiled checker texture."""
    x0, y0 = lo
    x1, y1 = hi
    vertices = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = vertices[:, :2] / tile
    checker = np.kron((np.indices((2, 2)).sum(0) % 2), np.ones((8, 8), dtype=np.int64))
    image = np.where(checker[..., None] > 0, [150, 110, 70], [200, 160, 110]).astype(np.uint8)
    material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(image))
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    return ScenePart(mesh=mesh, class_id=int(class_id), instance_id=instance_id, kind="shell", name=name)


def box_room_scene(
    furnished: bool = True, size: tuple[float, float] = (5.0, 4.0), height: float = 2.6
) -> SemanticScene:
    """A rectangular room with 0.1 m walls, a textured floor, a ceiling slab and (optionally) furniture.

    The interior spans ``[0, size[0]] x [0, size[1]] x [0, height]``; the floor's top is at z = 0.
    """
    sx, sy = size
    t = 0.1
    parts: list[ScenePart] = [
        textured_quad_part((0.0, 0.0), (sx, sy), 0.0, ClassId.FLOOR, 1, name="floor"),
        box_part(
            (-t, -t, height),
            (sx + t, sy + t, height + t),
            ClassId.CEILING,
            2,
            "shell",
            (240, 240, 235),
            "ceiling",
        ),
        box_part((-t, -t, 0.0), (0.0, sy + t, height), ClassId.WALL, 3, "shell", (200, 200, 190), "wall_w"),
        box_part(
            (sx, -t, 0.0), (sx + t, sy + t, height), ClassId.WALL, 4, "shell", (200, 195, 185), "wall_e"
        ),
        box_part((0.0, -t, 0.0), (sx, 0.0, height), ClassId.WALL, 5, "shell", (205, 200, 190), "wall_s"),
        box_part((0.0, sy, 0.0), (sx, sy + t, height), ClassId.WALL, 6, "shell", (195, 190, 180), "wall_n"),
        box_part(
            (1.5, sy - 0.02, 0.9),
            (3.0, sy + 0.02, 2.0),
            ClassId.WINDOW,
            7,
            "shell",
            (120, 160, 210),
            "window",
        ),
    ]
    if furnished:
        parts += [
            box_part((0.1, 0.1, 0.0), (2.1, 1.6, 0.5), ClassId.BED, 10, "solid", (230, 190, 140), "bed"),
            box_part(
                (3.0, 1.5, 0.7), (4.2, 2.3, 0.76), ClassId.TABLE, 11, "solid", (120, 80, 50), "table_top"
            ),
        ]
        for i, (x, y) in enumerate([(3.05, 1.55), (4.1, 1.55), (3.05, 2.2), (4.1, 2.2)]):
            parts.append(
                box_part(
                    (x, y, 0.0),
                    (x + 0.05, y + 0.05, 0.7),
                    ClassId.TABLE,
                    11,
                    "solid",
                    (110, 75, 45),
                    f"leg{i}",
                )
            )
        parts += [
            box_part((3.3, 0.9, 0.0), (3.75, 1.35, 0.9), ClassId.CHAIR, 12, "solid", (200, 200, 90), "chair"),
            box_part((0.2, 2.6, 0.0), (2.2, 3.5, 0.8), ClassId.SOFA, 13, "solid", (140, 100, 180), "sofa"),
            box_part(
                (4.5, 0.3, 0.0), (4.95, 1.3, 1.8), ClassId.FURNITURE, 14, "solid", (250, 130, 20), "cabinet"
            ),
            box_part((4.9, 1.8, 1.0), (4.98, 3.0, 1.7), ClassId.TVS, 15, "solid", (30, 30, 30), "tv"),
            box_part(
                (3.4, 1.7, 0.76),
                (3.6, 1.9, 0.96),
                ClassId.OBJECTS,
                16,
                "solid",
                (200, 60, 60),
                "box_on_table",
            ),
            box_part((3.9, 2.0, 0.76), (4.0, 2.1, 1.0), ClassId.OBJECTS, 17, "solid", (60, 160, 60), "vase"),
        ]
    floor = np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]])
    return SemanticScene(
        parts=parts, floor_polygons=[floor], floor_z=0.0, name="box-room", metadata={"size": list(size)}
    )
