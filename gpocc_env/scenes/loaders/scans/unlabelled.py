"""Any mesh without labels (PLY, GLB, glTF, OBJ): classes from geometry (:mod:`.geometry`), with a warning."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.options import SceneLoadOptions
from gpocc_env.scenes.loaders.ply_reader import read_ply
from gpocc_env.scenes.loaders.scans.build import scene_from_face_classes
from gpocc_env.scenes.loaders.scans.common import grey_colors, to_world
from gpocc_env.scenes.loaders.scans.geometry import classify_by_geometry, likely_up_axis
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)


def read_triangles(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(vertices [V, 3] file frame, faces [F, 3], colours [V, 3] uint8 or None)`` of any supported mesh file."""
    if path.suffix.lower() == ".ply":
        ply = read_ply(path)
        return ply.vertices, ply.triangles, ply.vertex_colors()
    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise SceneLoadError(
            f"{path}: cannot read the file as {path.suffix[1:].upper()} ({type(err).__name__}: {err})",
            "unreadable",
        ) from err
    vertices, faces, colors, offset = [], [], [], 0
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        vertices.append(trimesh.transform_points(geom.vertices, transform))
        faces.append(np.asarray(geom.faces, dtype=np.int64) + offset)
        try:
            colors.append(np.asarray(geom.visual.to_color().vertex_colors)[:, :3].astype(np.uint8))
        except Exception:  # a material without colours: grey
            colors.append(grey_colors(len(geom.vertices)))
        offset += len(geom.vertices)
    if not faces:
        raise SceneLoadError(
            f"{path}: contains no triangle geometry (no mesh with faces); nothing to load", "unreadable"
        )
    return np.concatenate(vertices), np.concatenate(faces), np.concatenate(colors)


def load_unlabelled(path: Path, options: SceneLoadOptions, up_axis: str | None = None) -> SemanticScene:
    """Load ``path`` classifying its faces by geometry.

    Args:
        path: The mesh file.
        options: Loader options (``unit_scale``).
        up_axis: The file's up axis; None (or ``"auto"``) takes the axis most face area is
            perpendicular to (floor and ceiling together outweigh any one wall).
    """
    vertices, faces, colors = read_triangles(path)
    if len(faces) == 0:
        raise SceneLoadError(
            f"{path}: has no faces (a point cloud or empty mesh); a triangle mesh is needed", "unreadable"
        )
    if up_axis in (None, "auto"):
        axis = likely_up_axis(vertices, faces)
        if axis == 0:
            raise SceneLoadError(
                f"{path}: most of its surface faces along x, which cannot be a file's up axis here; "
                "rotate the file so that y or z is up",
                "implausible",
            )
        up_axis = "y" if axis == 1 else "z"
    world = to_world(vertices, path, up_axis, options)
    classes, facts = classify_by_geometry(world, faces)
    message = (
        f"{path}: has no labels; classes from geometry: floor at z = {facts['floor_z']}, ceiling at "
        f"z = {facts['ceiling_z']}, {facts['walls']} wall planes, everything else 'objects' "
        "(label the file for real classes)"
    )
    logger.warning(message)
    warnings.warn(message, UserWarning, stacklevel=4)
    return scene_from_face_classes(
        world,
        faces,
        classes,
        colors if colors is not None else grey_colors(len(world)),
        path,
        path.name.split(".")[0],
        {
            "source": str(path),
            "format": "geometry",
            "up_axis": up_axis,
            "unit_scale": options.unit_scale,
            **facts,
        },
    )
