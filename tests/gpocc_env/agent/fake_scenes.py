"""Small hand-built scenes for the agent, mapper and env tests (no generator needed)."""

from __future__ import annotations

import numpy as np
import trimesh

from gpocc_env.scenes.scene import ScenePart, SemanticScene


def _box(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(
        extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2)
    )


def box_room(
    size: tuple[float, float] = (4.0, 3.0),
    height: float = 2.6,
    wall: float = 0.1,
    divider: bool = False,
    table: bool = True,
) -> SemanticScene:
    """A rectangular room ``[0, sx] x [0, sy]`` with walls outside it, optional table and divider wall.

    The divider (when on) is a wall at ``x = sx / 2`` spanning y in ``[0, 0.6 * sy]``; the table is a
    0.8 x 0.6 m box, 0.75 m high, near the ``(+x, +y)`` corner.
    """
    sx, sy = size
    parts = [
        ScenePart(_box((-wall, -wall, -0.05), (sx + wall, sy + wall, 0.0)), 2, 1, "shell", "floor"),
        ScenePart(
            _box((-wall, -wall, height), (sx + wall, sy + wall, height + 0.05)), 1, 2, "shell", "ceiling"
        ),
        ScenePart(_box((-wall, -wall, 0.0), (0.0, sy + wall, height)), 3, 3, "shell", "wall_w"),
        ScenePart(_box((sx, -wall, 0.0), (sx + wall, sy + wall, height)), 3, 4, "shell", "wall_e"),
        ScenePart(_box((0.0, -wall, 0.0), (sx, 0.0, height)), 3, 5, "shell", "wall_s"),
        ScenePart(_box((0.0, sy, 0.0), (sx, sy + wall, height)), 3, 6, "shell", "wall_n"),
    ]
    if divider:
        parts.append(
            ScenePart(
                _box((sx / 2 - 0.05, 0.0, 0.0), (sx / 2 + 0.05, 0.6 * sy, height)), 3, 7, "shell", "divider"
            )
        )
    if table:
        parts.append(
            ScenePart(_box((sx - 1.2, sy - 1.0, 0.0), (sx - 0.4, sy - 0.4, 0.75)), 8, 8, "solid", "table")
        )
    floor = [np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]])]
    return SemanticScene(parts=parts, floor_polygons=floor, floor_z=0.0, name="box-room")
