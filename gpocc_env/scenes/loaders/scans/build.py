"""Turning a labelled triangle soup (per-face classes) into a :class:`SemanticScene`.

Every scan format ends here: vertices already in the world frame (z up, metres), faces, a class per
face and optional vertex colours. The faces of each class become one part (a scan's objects are
not closed, so per-instance parts would buy nothing but draw calls).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.core.classes import IGNORE, ClassId
from gpocc_env.scenes.loaders.common import floor_region, kind_for
from gpocc_env.scenes.scene import ScenePart, SemanticScene


def submesh(
    vertices: np.ndarray,  # [V, 3] world
    faces: np.ndarray,  # [F, 3]
    colors: np.ndarray | None,  # [V, 3] or [V, 4] uint8
    keep: np.ndarray,  # [F] bool or indices
) -> trimesh.Trimesh:
    """The mesh of the faces ``keep``, with only the vertices they use (no trimesh processing)."""
    sub = faces[keep]
    used, inverse = np.unique(sub.reshape(-1), return_inverse=True)
    kwargs = {}
    if colors is not None:
        kwargs["vertex_colors"] = colors[used]
    return trimesh.Trimesh(vertices[used], inverse.reshape(-1, 3), process=False, **kwargs)


def scene_from_face_classes(
    vertices: np.ndarray,  # [V, 3] world
    faces: np.ndarray,  # [F, 3]
    face_classes: np.ndarray,  # [F] class ids 1..11 or 255
    colors: np.ndarray | None,  # [V, 3] uint8 or None
    path: Path,
    name: str,
    metadata: dict,
) -> SemanticScene:
    """One part per class present; the floor region and height from the floor faces."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    face_classes = np.asarray(face_classes, dtype=np.int64)
    order = np.argsort(face_classes, kind="stable")
    values, starts = np.unique(face_classes[order], return_index=True)
    ends = np.append(starts[1:], len(order))
    parts = []
    for instance, (class_id, s, e) in enumerate(zip(values, starts, ends, strict=True), start=1):
        mesh = submesh(vertices, faces, colors, np.sort(order[s:e]))
        label = "unknown" if class_id == IGNORE else ClassId(int(class_id)).name.lower()
        parts.append(ScenePart(mesh, int(class_id), instance, kind_for(int(class_id), mesh), label))
    polygons, floor_z = floor_region(parts, path)
    return SemanticScene(parts=parts, floor_polygons=polygons, floor_z=floor_z, name=name, metadata=metadata)
