"""Replica: ``<scene>/mesh.ply`` (colours) with ``habitat/mesh_semantic.ply`` and ``habitat/info_semantic.json``.

``mesh_semantic.ply`` is the quad mesh with a per-face ``object_id``; ``info_semantic.json`` lists
``objects`` (``id``, ``class_id``, ``class_name``) and ``classes`` (``id``, ``name``). Each face's
object gives its class name, which the class table's name rules map to our classes. The scene is
z up in metres (Replica's frame). Colours are the semantic mesh's own vertex colours when it has
them, else those of ``mesh.ply`` when its vertices match.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.options import SceneLoadOptions
from gpocc_env.scenes.loaders.ply_reader import read_ply
from gpocc_env.scenes.loaders.scans.build import scene_from_face_classes
from gpocc_env.scenes.loaders.scans.common import grey_colors, to_world, warn_unmapped
from gpocc_env.scenes.scene import SemanticScene

SEMANTIC_MESH = Path("habitat") / "mesh_semantic.ply"
SEMANTIC_INFO = Path("habitat") / "info_semantic.json"


def replica_root(path: Path) -> Path | None:
    """The Replica scene folder ``path`` names (the folder, its ``mesh.ply`` or its semantic mesh), or None."""
    for root in (path, path.parent, path.parent.parent):
        named = path in (root, root / "mesh.ply", root / SEMANTIC_MESH) or path.parent == root / "habitat"
        if named and root.is_dir() and (root / SEMANTIC_MESH).is_file():
            return root
    return None


def _object_names(info_path: Path) -> dict[int, str]:
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError) as err:
        raise SceneLoadError(
            f"{info_path}: cannot read the Replica semantic info ({err})", "unreadable"
        ) from err
    classes = {int(c["id"]): str(c.get("name", "")) for c in info.get("classes", []) if "id" in c}
    names = {}
    for obj in info.get("objects", []):
        name = obj.get("class_name") or classes.get(int(obj.get("class_id", -1)), "")
        names[int(obj["id"])] = str(name)
    if not names:
        raise SceneLoadError(f"{info_path}: lists no objects; the scene has no labels", "unlabelled")
    return names


def load_replica(path: Path, options: SceneLoadOptions, up_axis: str = "z") -> SemanticScene:
    """Load a Replica scene (see the module docstring).

    Raises:
        SceneLoadError: The semantic mesh or info is missing (``"unlabelled"``) or unreadable.
    """
    root = replica_root(path)
    if root is None:
        raise SceneLoadError(
            f"{path}: not a Replica scene: no {SEMANTIC_MESH} in it or above it", "unsupported"
        )
    info_path = root / SEMANTIC_INFO
    if not info_path.is_file():
        raise SceneLoadError(
            f"{root}: has no labels: {SEMANTIC_INFO} is missing (or pass scene_options={{'format': 'geometry'}})",
            "unlabelled",
        )
    names = _object_names(info_path)
    ply = read_ply(root / SEMANTIC_MESH)
    if "object_id" not in ply.face:
        raise SceneLoadError(
            f"{root / SEMANTIC_MESH}: has no labels: no per-face property 'object_id' "
            f"(face properties: {sorted(ply.face)})",
            "unlabelled",
        )
    vertices = to_world(ply.vertices, root / SEMANTIC_MESH, up_axis, options)
    object_of_face = ply.face_values("object_id").astype(np.int64)
    table = options.table
    ids, inverse = np.unique(object_of_face, return_inverse=True)
    classes_of_ids = []
    unmapped: set[str] = set()
    for i in ids:
        name = names.get(int(i), "")
        c = table.class_of_name(name)
        if name and table.names.match(name) is None and c != 255:
            unmapped.add(name)
        classes_of_ids.append(c)
    classes = np.asarray(classes_of_ids, dtype=np.int64)[inverse.reshape(-1)]
    warn_unmapped(info_path, "class names", sorted(unmapped), options)
    colors = ply.vertex_colors()
    if colors is None and (root / "mesh.ply").is_file():
        colors = read_ply(root / "mesh.ply").vertex_colors()
        if colors is not None and len(colors) != len(vertices):
            colors = None
    if colors is None:
        colors = grey_colors(len(vertices))
    return scene_from_face_classes(
        vertices,
        ply.triangles,
        classes,
        colors,
        root,
        root.name,
        {"source": str(root), "format": "replica", "up_axis": up_axis, "unit_scale": options.unit_scale,
         "unknown_names": sorted(unmapped)},
    )  # fmt: skip
