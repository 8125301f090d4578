"""Loaders for scenes made elsewhere: GLB / glTF / OBJ with named nodes, labelled PLY meshes."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.io import FORMAT_NAME, load_scene
from gpocc_env.scenes.loaders.common import AxisOptions, UpAxis
from gpocc_env.scenes.loaders.mesh_loader import MESH_SUFFIXES, load_mesh_scene
from gpocc_env.scenes.loaders.name_rules import DEFAULT_RULES, NameRules, UnknownPolicy
from gpocc_env.scenes.loaders.ply_loader import NYU40_TO_CLASS, load_labeled_ply
from gpocc_env.scenes.scene import SemanticScene

SUPPORTED_SUFFIXES = (*MESH_SUFFIXES, ".ply")


def _is_own_format(path: Path) -> bool:
    """A GLB saved by :func:`save_scene` (its sidecar sits next to it)."""
    sidecar = path.with_suffix(".json")
    if path.suffix.lower() != ".glb" or not sidecar.is_file():
        return False
    try:
        head = sidecar.read_text(encoding="utf-8")[:200]
    except (OSError, UnicodeDecodeError):
        return False
    return FORMAT_NAME in head


def load_scene_file(
    path: str | Path,
    rules: NameRules | None = None,
    up_axis: UpAxis | None = None,
    unit_scale: float = 1.0,
    label_field: str = "label",
    label_map: Mapping[int, int] | None = None,
) -> SemanticScene:
    """Load any supported scene file into a :class:`SemanticScene` (world frame, z up, metres).

    ``.glb`` with a gpocc sidecar -> :func:`load_scene`; ``.glb`` / ``.gltf`` / ``.obj`` ->
    classes from node names (:func:`load_mesh_scene`); ``.ply`` -> per-vertex labels
    (:func:`load_labeled_ply`).

    Args:
        path: The file.
        rules: Name -> class rules and the unknown-name policy (``NameRules()`` by default).
        up_axis: The file's up axis; None takes the format's convention: y for glTF / OBJ, z for PLY.
        unit_scale: Metres per file unit.
        label_field: PLY label property name.
        label_map: PLY label -> class map (NYU40 by default).

    Raises:
        SceneLoadError: Missing / unreadable file, unsupported type, no geometry, no labels, vertices
            holding NaN / inf, or an extent past :data:`~gpocc_env.core.limits.MAX_SCENE_EXTENT_M`.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES and suffix != ".json":
        raise SceneLoadError(
            f"{path}: unsupported scene file type {suffix!r}; supported: {SUPPORTED_SUFFIXES}"
        )
    own = suffix == ".json" or _is_own_format(path)
    if own and (up_axis not in (None, "y") or unit_scale != 1.0):
        raise ValueError(f"{path}: a saved gpocc scene is already in world units; drop up_axis / unit_scale")
    try:
        if own:
            return load_scene(path)
        if suffix == ".ply":
            axes = AxisOptions(up_axis or "z", unit_scale)
            return load_labeled_ply(path, axes, label_field, label_map, rules)
        return load_mesh_scene(path, rules, AxisOptions(up_axis or "y", unit_scale))
    except SceneLoadError:
        raise
    except ValueError as err:  # the scene's own checks (NaN vertices, extent, options): name the file
        raise SceneLoadError(f"{path}: {err}") from err


__all__ = [
    "DEFAULT_RULES",
    "NYU40_TO_CLASS",
    "SUPPORTED_SUFFIXES",
    "AxisOptions",
    "NameRules",
    "SceneLoadError",
    "UnknownPolicy",
    "UpAxis",
    "load_labeled_ply",
    "load_mesh_scene",
    "load_scene_file",
]
