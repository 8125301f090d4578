"""Matterport3D: ``<house>/house_segmentations/<house>.ply`` with Matterport's ``category_mapping.tsv``.

The segmentation mesh has per-face ``category_id`` (a row ``index`` of ``category_mapping.tsv``;
0 or -1 = none), ``segment_id`` and ``material_id``, and real vertex colours. A category maps to
our classes by its ``mpcat40index`` column, else its ``nyu40id``, else its names through the name
rules. The tsv ships in Matterport's ``metadata/`` folder, not with each house: it is looked for
beside the mesh and in the folders above it (and their ``metadata/``), or given with the
``category_mapping`` option. z up, metres.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from gpocc_env.core.classes import IGNORE
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.options import SceneLoadOptions
from gpocc_env.scenes.loaders.ply_reader import read_ply
from gpocc_env.scenes.loaders.scans.build import scene_from_face_classes
from gpocc_env.scenes.loaders.scans.common import grey_colors, to_world, warn_unmapped
from gpocc_env.scenes.scene import SemanticScene

MAPPING_NAME = "category_mapping.tsv"


def find_category_mapping(path: Path, given: str | None) -> Path | None:
    if given:
        return Path(given) if Path(given).is_file() else None
    folder = path.parent
    for _ in range(5):
        for candidate in (folder / MAPPING_NAME, folder / "metadata" / MAPPING_NAME):
            if candidate.is_file():
                return candidate
        folder = folder.parent
    return None


def read_category_mapping(path: Path) -> dict[int, dict[str, str]]:
    """``{index: row}`` of Matterport's ``category_mapping.tsv`` (tab separated, header row)."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f, delimiter="\t"))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise SceneLoadError(f"{path}: cannot read the category mapping ({err})", "unreadable") from err
    if not rows or "index" not in rows[0]:
        raise SceneLoadError(
            f"{path}: not Matterport's category_mapping.tsv (no 'index' column)", "unreadable"
        )
    return {int(r["index"]): r for r in rows if str(r.get("index", "")).strip().lstrip("-").isdigit()}


def _int(text: str | None) -> int | None:
    value = str(text or "").strip()
    return int(value) if value.lstrip("-").isdigit() else None


def _class_of_row(row: dict[str, str] | None, options: SceneLoadOptions) -> tuple[int, bool]:
    """``(class, known)`` of a category row (None: no category): mpcat40, else NYU40, else the names."""
    table = options.table
    if row is None:
        return IGNORE, True
    for column, vocabulary in (("mpcat40index", "mpcat40"), ("nyu40id", "nyu40")):
        value = _int(row.get(column))
        if value is not None and value > 0:
            c = table.class_of_id(vocabulary, value)
            if c is not None:
                return c, True
    for column in ("category", "raw_category", "mpcat40", "nyu40class"):
        name = str(row.get(column, "")).strip()
        if name and table.names.match(name) is not None:
            return table.class_of_name(name), True
    if _int(row.get("mpcat40index")) in (0, 41):  # void / unlabeled
        return IGNORE, True
    return table.names.unknown_class(), False


def load_matterport(path: Path, options: SceneLoadOptions, up_axis: str = "z") -> SemanticScene:
    """Load a Matterport3D house segmentation (see the module docstring).

    Raises:
        SceneLoadError: no ``category_id`` property or no mapping (``"unlabelled"``), unreadable files.
    """
    ply = read_ply(path)
    if "category_id" not in ply.face:
        raise SceneLoadError(
            f"{path}: has no labels: no per-face property 'category_id' (face properties: {sorted(ply.face)})",
            "unlabelled",
        )
    mapping_path = find_category_mapping(path, options.category_mapping)
    if mapping_path is None:
        raise SceneLoadError(
            f"{path}: has no labels without Matterport's {MAPPING_NAME} (metadata/ of the Matterport repository): "
            "put it beside the house or pass scene_options={'category_mapping': '/path/to/category_mapping.tsv'}",
            "unlabelled",
        )
    rows = read_category_mapping(mapping_path)
    vertices = to_world(ply.vertices, path, up_axis, options)
    ids, inverse = np.unique(ply.face_values("category_id").astype(np.int64), return_inverse=True)
    mapped, unmapped = [], []
    for i in ids:
        row = rows.get(int(i)) if i > 0 else None
        if i > 0 and row is None:
            unmapped.append(int(i))
            mapped.append(options.table.names.unknown_class())
            continue
        c, known = _class_of_row(row, options)
        if not known:
            unmapped.append(int(i))
        mapped.append(c)
    classes = np.asarray(mapped, dtype=np.int64)[inverse.reshape(-1)]
    warn_unmapped(path, "category ids", unmapped, options)
    colors = ply.vertex_colors()
    house = path.stem
    return scene_from_face_classes(
        vertices,
        ply.triangles,
        classes,
        colors if colors is not None else grey_colors(len(vertices)),
        path,
        house,
        {"source": str(path), "format": "mp3d", "category_mapping": str(mapping_path), "up_axis": up_axis,
         "unit_scale": options.unit_scale, "unknown_categories": unmapped},
    )  # fmt: skip
