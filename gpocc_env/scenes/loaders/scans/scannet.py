"""ScanNet (and any PLY with an integer label property): ``<scene>_vh_clean_2.labels.ply``.

The labelled mesh carries a per-vertex NYU40 ``label`` (0 = unannotated) and vertex colours that
are the label palette, so RGB would give the labels away: the photo colours come from
``<scene>_vh_clean_2.ply`` beside it, which has the same vertices in the same order. Each face takes
the majority label of its three vertices; per-face labels (a ``face`` property) are used as they are.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gpocc_env.core.classes import IGNORE
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.options import SceneLoadOptions
from gpocc_env.scenes.loaders.ply_reader import read_ply
from gpocc_env.scenes.loaders.scans.build import scene_from_face_classes
from gpocc_env.scenes.loaders.scans.common import grey_colors, majority_of_three, to_world, warn_unmapped
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)

LABELS_SUFFIX = "_vh_clean_2.labels.ply"
COLOR_SUFFIX = "_vh_clean_2.ply"


def scannet_pair(path: Path) -> tuple[Path, Path]:
    """``(labels file, colour file)`` of a ScanNet scan given either of them."""
    name = path.name
    if name.endswith(LABELS_SUFFIX):
        stem = name[: -len(LABELS_SUFFIX)]
    elif name.endswith(COLOR_SUFFIX):
        stem = name[: -len(COLOR_SUFFIX)]
    else:
        return path, path
    return path.with_name(stem + LABELS_SUFFIX), path.with_name(stem + COLOR_SUFFIX)


def has_label_property(path: Path, label_field: str) -> bool:
    ply = read_ply(path)
    return label_field in ply.vertex or label_field in ply.face


def load_labelled_ply(
    path: Path,
    options: SceneLoadOptions,
    up_axis: str = "z",
    label_map: Mapping[int, int] | None = None,
) -> SemanticScene:
    """Load a labelled PLY (ScanNet's layout by default; see the module docstring).

    Args:
        path: The labels file (or ScanNet's colour file, whose labels file is then read).
        options: Loader options (``label_field``, the class table, ``unknown``).
        up_axis: The file's up axis.
        label_map: Label -> class; the table's NYU40 column (with ``class_map``) by default.

    Raises:
        SceneLoadError: No faces (``"unreadable"``), no label property (``"unlabelled"``).
    """
    labels_path, color_path = scannet_pair(path)
    if not labels_path.is_file():
        raise SceneLoadError(
            f"{path}: has no labels: the labelled mesh {labels_path.name} is not beside it "
            "(or pass scene_options={'format': 'geometry'} to classify by geometry)",
            "unlabelled",
        )
    ply = read_ply(labels_path)
    if len(ply.triangles) == 0:
        raise SceneLoadError(
            f"{labels_path}: has no faces (a point cloud or empty mesh); a labelled triangle mesh is needed",
            "unreadable",
        )
    field = options.label_field
    if field in ply.vertex:
        labels = majority_of_three(ply.vertex[field].astype(np.int64), ply.triangles)
    elif field in ply.face:
        labels = ply.face_values(field).astype(np.int64)
    else:
        raise SceneLoadError(
            f"{labels_path}: has no labels: no per-vertex or per-face property {field!r} (vertex properties: "
            f"{sorted(ply.vertex)}, face properties: {sorted(ply.face)}). ScanNet's labelled meshes are the "
            f"*{LABELS_SUFFIX} files; pass label_field=... if the property has another name, or "
            "scene_options={'format': 'geometry'} to classify by geometry",
            "unlabelled",
        )
    vertices = to_world(ply.vertices, labels_path, up_axis, options)
    table = options.table
    values, inverse = np.unique(labels, return_inverse=True)
    unmapped: list[int] = []
    mapped = []
    for v in values:
        if label_map is not None:
            c = IGNORE if v == 0 else label_map.get(int(v))
        else:
            c = table.class_of_id("nyu40", int(v))
        if c is None:
            unmapped.append(int(v))
            c = table.names.unknown_class()
        mapped.append(c)
    classes = np.asarray(mapped, dtype=np.int64)[inverse.reshape(-1)]
    warn_unmapped(labels_path, "labels", unmapped, options)
    colors = _photo_colors(labels_path, color_path, len(vertices), ply.vertex_colors())
    return scene_from_face_classes(
        vertices,
        ply.triangles,
        classes,
        colors,
        labels_path,
        labels_path.name.split(".")[0],
        {
            "source": str(labels_path),
            "format": "scannet" if labels_path != color_path else "labelled_ply",
            "up_axis": up_axis,
            "unit_scale": options.unit_scale,
            "label_field": field,
            "unknown_labels": unmapped,
        },
    )


def _photo_colors(labels_path: Path, color_path: Path, n: int, own: np.ndarray | None) -> np.ndarray | None:
    """The photo colours of ScanNet's colour mesh; a plain labelled PLY keeps its own colours."""
    if labels_path == color_path:
        return own
    if color_path.is_file():
        colors = read_ply(color_path).vertex_colors()
        if colors is not None and len(colors) == n:
            return colors
        message = f"{color_path}: its vertices do not match {labels_path.name}; RGB is plain grey"
    else:
        message = f"{labels_path}: no {color_path.name} beside it for the photo colours; RGB is plain grey"
    logger.warning(message)
    warnings.warn(message, UserWarning, stacklevel=4)
    return grey_colors(n)
