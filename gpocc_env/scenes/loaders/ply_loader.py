"""Loading labelled PLY meshes: ScanNet's ``*_vh_clean_2.labels.ply`` layout.

Those files carry a per-vertex ``label`` property holding an NYU40 id (0 = unannotated). Each face
takes the majority label of its three vertices (the first vertex's when all three differ), the
NYU40 ids are mapped to our 11 classes, and the faces of each class become one part.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.core.classes import IGNORE, ClassId
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.common import AxisOptions, check_file, floor_region, kind_for
from gpocc_env.scenes.loaders.name_rules import NameRules
from gpocc_env.scenes.scene import ScenePart, SemanticScene

logger = logging.getLogger(__name__)

_C = ClassId
# NYU40 id -> our class. The 11-class grouping of SSCNet (Song et al. 2017) for NYUv2, which
# MonoScene, ISO's Occ-ScanNet and EmbodiedOcc-ScanNet use: structure (door -> wall; blinds, curtain
# -> window; floor mat -> floor), the furniture classes kept (desk, counter -> table), storage
# furniture grouped (cabinet, bookshelf, shelves, dresser, night stand, refrigerator, other
# furniture), every small or other thing -> objects. Shower curtain, toilet, sink and bathtub have
# no 11-class home; like the SSC datasets we put them with objects. Id 0 (unannotated) is 255.
NYU40_TO_CLASS: dict[int, int] = {
    1: _C.WALL, 2: _C.FLOOR, 3: _C.FURNITURE, 4: _C.BED, 5: _C.CHAIR, 6: _C.SOFA, 7: _C.TABLE,
    8: _C.WALL, 9: _C.WINDOW, 10: _C.FURNITURE, 11: _C.OBJECTS, 12: _C.TABLE, 13: _C.WINDOW,
    14: _C.TABLE, 15: _C.FURNITURE, 16: _C.WINDOW, 17: _C.FURNITURE, 18: _C.OBJECTS, 19: _C.OBJECTS,
    20: _C.FLOOR, 21: _C.OBJECTS, 22: _C.CEILING, 23: _C.OBJECTS, 24: _C.FURNITURE, 25: _C.TVS,
    26: _C.OBJECTS, 27: _C.OBJECTS, 28: _C.OBJECTS, 29: _C.OBJECTS, 30: _C.OBJECTS, 31: _C.OBJECTS,
    32: _C.FURNITURE, 33: _C.OBJECTS, 34: _C.OBJECTS, 35: _C.OBJECTS, 36: _C.OBJECTS, 37: _C.OBJECTS,
    38: _C.OBJECTS, 39: _C.FURNITURE, 40: _C.OBJECTS,
}  # fmt: skip
UNANNOTATED = 0


def _face_labels(vertex_labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``[V]`` vertex labels, ``[F, 3]`` faces -> ``[F]`` majority label (first vertex on a 3-way tie)."""
    a, b, c = (vertex_labels[faces[:, i]] for i in range(3))
    return np.where((b == c) & (a != b), b, a)


def load_labeled_ply(
    path: str | Path,
    axes: AxisOptions | None = None,
    label_field: str = "label",
    label_map: Mapping[int, int] | None = None,
    rules: NameRules | None = None,
) -> SemanticScene:
    """Load a PLY mesh with a per-vertex (or per-face) integer label property.

    Args:
        path: The ``.ply`` file.
        axes: Up axis and unit; z up in metres (ScanNet's convention) by default.
        label_field: Name of the label property.
        label_map: Label -> class 1..11 (or 255); :data:`NYU40_TO_CLASS` by default.
        rules: Only its ``unknown`` policy is used: labels missing from the map become objects (11)
            or 255, with a warning listing them. Label 0 (unannotated) is always 255.

    Raises:
        SceneLoadError: Unreadable file, no faces, or no label property.
    """
    path = check_file(path, (".ply",))
    axes = AxisOptions("z") if axes is None else axes
    label_map = NYU40_TO_CLASS if label_map is None else dict(label_map)
    rules = NameRules() if rules is None else rules
    try:
        mesh = trimesh.load(str(path), file_type="ply", process=False)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise SceneLoadError(f"{path}: cannot read the file as PLY ({type(err).__name__}: {err})") from err
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneLoadError(
            f"{path}: has no faces (a point cloud or empty mesh); a labelled triangle mesh is needed"
        )
    finite = np.isfinite(np.asarray(mesh.vertices)).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise SceneLoadError(
            f"{path}: {len(bad)} of its {len(finite)} vertices hold NaN or inf, the first is vertex "
            f"{int(bad[0])} = {np.asarray(mesh.vertices)[bad[0]].tolist()}; fix or remove them in the file"
        )
    raw = mesh.metadata.get("_ply_raw", {})
    vertex_fields = _fields(raw, "vertex")
    face_fields = _fields(raw, "face")
    if label_field in vertex_fields:
        labels = _face_labels(
            np.asarray(raw["vertex"]["data"][label_field]).astype(np.int64).ravel(), mesh.faces
        )
    elif label_field in face_fields:
        labels = np.asarray(raw["face"]["data"][label_field]).astype(np.int64).ravel()
    else:
        raise SceneLoadError(
            f"{path}: has no labels: no per-vertex or per-face property {label_field!r} (vertex properties: "
            f"{vertex_fields}, face properties: {face_fields}). ScanNet's labelled meshes are the "
            f"*_vh_clean_2.labels.ply files; pass label_field=... if the property has another name"
        )
    mesh.vertices = axes.to_world(mesh.vertices)
    unknown_ids = sorted(int(v) for v in np.unique(labels) if v != UNANNOTATED and int(v) not in label_map)
    values, inverse = np.unique(labels, return_inverse=True)
    mapped = [IGNORE if v == UNANNOTATED else label_map.get(int(v), rules.unknown_class()) for v in values]
    classes = np.asarray(mapped, dtype=np.int64)[inverse.ravel()]
    if unknown_ids:
        target = "objects (11)" if rules.unknown == "objects" else "unknown (255, ignored)"
        message = f"{path}: labels {unknown_ids} are not in the label map and became {target}"
        logger.warning(message)
        warnings.warn(message, UserWarning, stacklevel=2)
    parts = []
    for instance, class_id in enumerate(np.unique(classes), start=1):
        faces = np.flatnonzero(classes == class_id)
        sub = mesh.submesh([faces], append=True, repair=False)
        name = "unknown" if class_id == IGNORE else ClassId(int(class_id)).name.lower()
        parts.append(ScenePart(sub, int(class_id), instance, kind_for(int(class_id), sub), name))
    polygons, floor_z = floor_region(parts, path)
    return SemanticScene(
        parts=parts,
        floor_polygons=polygons,
        floor_z=floor_z,
        name=path.name.split(".")[0],
        metadata={
            "source": str(path),
            "up_axis": axes.up_axis,
            "unit_scale": axes.unit_scale,
            "label_field": label_field,
            "unknown_labels": unknown_ids,
        },
    )


def _fields(raw: dict, element: str) -> list[str]:
    """Property names of a PLY element as trimesh keeps them (a structured array for binary files,
    a dict of arrays for ASCII ones)."""
    data = raw.get(element, {}).get("data") if isinstance(raw, dict) else None
    if isinstance(data, dict):
        return list(data)
    names = getattr(getattr(data, "dtype", None), "names", None)
    return list(names) if names else []
