"""HM3D-Semantics: ``<id>.basis.glb`` / ``<id>.glb`` with ``<id>.semantic.glb`` and ``<id>.semantic.txt``.

``semantic.glb`` is the scene's geometry painted in one flat colour per object instance (vertex
colours, or a texture that is sampled at the vertices); ``semantic.txt`` lists the instances, one
per line after a title line: ``id,HEX,"category",region``. A face takes the instance of its
vertices' colour (majority of three) and the instance's category gives the class through the class
table's name rules; a colour that no line lists is unannotated (255). glTF is y up, in metres.

The RGB the env renders is a neutral grey: the semantic mesh's colours are the labels, and the
textured ``.glb`` (Basis-compressed in the ``.basis.glb`` release) is not decoded here.
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.core.classes import IGNORE
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.options import SceneLoadOptions
from gpocc_env.scenes.loaders.scans.build import scene_from_face_classes
from gpocc_env.scenes.loaders.scans.common import grey_colors, majority_of_three, to_world, warn_unmapped
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)


def hm3d_files(path: Path) -> tuple[Path, Path] | None:
    """``(semantic.glb, semantic.txt)`` of the HM3D scene ``path`` names (any of its GLBs), or None."""
    name = path.name
    for ending in (".semantic.glb", ".basis.glb", ".glb"):
        if name.endswith(ending):
            stem = name[: -len(ending)]
            glb, txt = path.with_name(stem + ".semantic.glb"), path.with_name(stem + ".semantic.txt")
            return (glb, txt) if glb.is_file() else None
    return None


def read_semantic_txt(path: Path) -> dict[int, tuple[int, str]]:
    """``{packed RGB: (instance id, category)}`` from an HM3D ``semantic.txt``."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise SceneLoadError(f"{path}: cannot read the HM3D semantic table ({err})", "unreadable") from err
    out = {}
    for row in csv.reader(lines):
        if len(row) < 3 or not row[0].strip().isdigit():
            continue  # the title line ("HM3D Semantic Annotations") and blank lines
        hex_color = row[1].strip().lstrip("#")
        try:
            rgb = int(hex_color, 16)
        except ValueError:
            raise SceneLoadError(
                f"{path}: line {row!r}: {row[1]!r} is not a hex colour", "unreadable"
            ) from None
        out[rgb] = (int(row[0]), row[2].strip())
    if not out:
        raise SceneLoadError(f"{path}: lists no objects; the scene has no labels", "unlabelled")
    return out


def _vertex_colors(mesh: trimesh.Trimesh) -> np.ndarray:
    visual = mesh.visual
    if isinstance(visual, trimesh.visual.texture.TextureVisuals):
        visual = visual.to_color()  # samples the texture at each vertex's uv
    return np.asarray(visual.vertex_colors)[:, :3].astype(np.int64)


def load_hm3d(path: Path, options: SceneLoadOptions, up_axis: str = "y") -> SemanticScene:
    """Load an HM3D-Semantics scene (see the module docstring).

    Raises:
        SceneLoadError: the semantic GLB / TXT missing (``"unlabelled"``) or unreadable.
    """
    files = hm3d_files(path)
    if files is None:
        raise SceneLoadError(
            f"{path}: has no labels: no <id>.semantic.glb beside it (HM3D-Semantics ships it with "
            "<id>.semantic.txt), or pass scene_options={'format': 'geometry'}",
            "unlabelled",
        )
    glb, txt = files
    if not txt.is_file():
        raise SceneLoadError(f"{glb}: has no labels: {txt.name} is missing beside it", "unlabelled")
    table_rows = read_semantic_txt(txt)
    try:
        scene = trimesh.load(str(glb), force="scene", process=False)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise SceneLoadError(
            f"{glb}: cannot read the file as GLB ({type(err).__name__}: {err})", "unreadable"
        ) from err
    vertices, faces, packed = [], [], []
    offset = 0
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        rgb = _vertex_colors(geom)
        vertices.append(trimesh.transform_points(geom.vertices, transform))
        faces.append(np.asarray(geom.faces, dtype=np.int64) + offset)
        packed.append((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2])
        offset += len(geom.vertices)
    if not faces:
        raise SceneLoadError(f"{glb}: contains no triangle geometry", "unreadable")
    v = to_world(np.concatenate(vertices), glb, up_axis, options)
    f = np.concatenate(faces)
    face_rgb = majority_of_three(np.concatenate(packed), f)
    keys, inverse = np.unique(face_rgb, return_inverse=True)
    table = options.table
    mapped, unmapped = [], set()
    for key in keys:
        entry = table_rows.get(int(key))
        if entry is None:
            mapped.append(IGNORE)
            continue
        category = entry[1]
        if table.names.match(category) is None and table.class_of_name(category) != IGNORE:
            unmapped.add(category)
        mapped.append(table.class_of_name(category))
    classes = np.asarray(mapped, dtype=np.int64)[inverse.reshape(-1)]
    warn_unmapped(txt, "categories", sorted(unmapped), options)
    message = f"{glb}: RGB is plain grey (the semantic mesh's colours are its labels)"
    logger.info(message)
    stem = glb.name[: -len(".semantic.glb")]
    return scene_from_face_classes(
        v,
        f,
        classes,
        grey_colors(len(v)),
        glb,
        stem,
        {"source": str(glb), "format": "hm3d", "up_axis": up_axis, "unit_scale": options.unit_scale,
         "unknown_names": sorted(unmapped)},
    )  # fmt: skip


__all__ = ["hm3d_files", "load_hm3d", "read_semantic_txt"]
