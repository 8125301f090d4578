"""Loaders for scenes made elsewhere: GLB / glTF / OBJ with named nodes, labelled PLY meshes, the public
scan layouts (ScanNet, Replica, HM3D-Semantics, Matterport3D) and unlabelled meshes.

:func:`load_scene_file` is the one entry point: it detects the layout, reads it with the options of
:class:`SceneLoadOptions`, checks the up axis, the size (naming the likely unit) and truncation, and
warns once when the floor, the walls or the ceiling are missing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.io import FORMAT_NAME, load_scene
from gpocc_env.scenes.loaders.checks import check_not_truncated, up_axis_problem, warn_missing_structure
from gpocc_env.scenes.loaders.class_table import MPCAT40_TO_CLASS, NYU40_TO_CLASS, ClassTable
from gpocc_env.scenes.loaders.common import AxisOptions, UpAxis
from gpocc_env.scenes.loaders.mesh_loader import MESH_SUFFIXES, load_mesh_scene
from gpocc_env.scenes.loaders.name_rules import DEFAULT_RULES, NameRules, UnknownPolicy
from gpocc_env.scenes.loaders.options import SCENE_FORMATS, SceneLoadOptions
from gpocc_env.scenes.loaders.ply_loader import load_labeled_ply
from gpocc_env.scenes.loaders.scans import (
    detect_format,
    load_hm3d,
    load_labelled_ply,
    load_matterport,
    load_replica,
    load_unlabelled,
)
from gpocc_env.scenes.scene import SemanticScene

SUPPORTED_SUFFIXES = (*MESH_SUFFIXES, ".ply")
# The up axis each layout uses when none is given: glTF and OBJ exports are y up, scans z up.
_CONVENTION = {"mesh": "y", "hm3d": "y", "labelled_ply": "z", "scannet": "z", "replica": "z", "mp3d": "z"}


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


def _reader(
    fmt: str, options: SceneLoadOptions, label_map: Mapping[int, int] | None
) -> Callable[..., SemanticScene]:
    def mesh(path: Path, up: str) -> SemanticScene:
        return load_mesh_scene(path, options.rules, AxisOptions(up, options.unit_scale))  # type: ignore[arg-type]

    readers: dict[str, Callable[[Path, str], SemanticScene]] = {
        "mesh": mesh,
        "labelled_ply": lambda p, up: load_labelled_ply(p, options, up, label_map),
        "scannet": lambda p, up: load_labelled_ply(p, options, up, label_map),
        "replica": lambda p, up: load_replica(p, options, up),
        "hm3d": lambda p, up: load_hm3d(p, options, up),
        "mp3d": lambda p, up: load_matterport(p, options, up),
    }
    return readers[fmt]


def _load_labelled(
    path: Path, fmt: str, options: SceneLoadOptions, label_map: Mapping[int, int] | None
) -> SemanticScene:
    """Read ``path`` as ``fmt``; with ``up_axis="auto"`` try the convention, then the other axis."""
    read = _reader(fmt, options, label_map)
    convention = _CONVENTION[fmt]
    if options.up_axis == "auto":
        candidates = [convention, "z" if convention == "y" else "y"]
    else:
        candidates = [options.up_axis or convention]
    problems = []
    for up in candidates:
        scene = read(path, up)
        problem = up_axis_problem(scene, up)
        if problem is None:
            return scene
        problems.append(problem)
    if options.up_axis == "auto":
        raise SceneLoadError(
            f"{path}: neither up axis gives a floor that faces up at the bottom of the scene ({'; '.join(problems)})",
            "implausible",
        )
    raise SceneLoadError(f"{path}: {problems[0]}", "implausible")


def load_scene_file(
    path: str | Path,
    rules: NameRules | None = None,
    up_axis: UpAxis | None = None,
    unit_scale: float = 1.0,
    label_field: str = "label",
    label_map: Mapping[int, int] | None = None,
    options: SceneLoadOptions | Mapping[str, Any] | None = None,
) -> SemanticScene:
    """Load any supported scene file into a :class:`SemanticScene` (world frame, z up, metres).

    ``.glb`` with a gpocc sidecar -> :func:`load_scene`; the public scan layouts by
    :func:`~gpocc_env.scenes.loaders.scans.detect_format`; ``.glb`` / ``.gltf`` / ``.obj`` -> classes
    from node names; ``.ply`` -> per-vertex / per-face labels; no labels at all -> classes from
    geometry, with a warning (``options.unlabelled="error"`` refuses instead).

    Args:
        path: The file (or a Replica scene folder).
        rules: Name -> class rules and the unknown-name policy (``NameRules()`` by default).
        up_axis: The file's up axis (``"z"`` / ``"y"``); overrides ``options.up_axis``.
        unit_scale: Metres per file unit; overrides ``options.unit_scale`` when not 1.
        label_field: PLY label property name; overrides ``options.label_field`` when not ``"label"``.
        label_map: PLY label -> class map (the NYU40 table by default).
        options: A :class:`SceneLoadOptions` or its dict (``scene_options`` of the env and CLIs).

    Raises:
        SceneLoadError: With ``reason`` ``"missing"``, ``"unreadable"`` (corrupt or truncated),
            ``"unlabelled"``, ``"unsupported"``, ``"implausible"`` (unit, up axis, extent) or ``"invalid"``.
    """
    path = Path(path)
    try:
        opts = SceneLoadOptions.from_dict(options)
        overrides: dict[str, Any] = {}
        if up_axis is not None:
            overrides["up_axis"] = up_axis
        if unit_scale != 1.0:
            overrides["unit_scale"] = unit_scale
        if label_field != "label":
            overrides["label_field"] = label_field
        if rules is not None:
            overrides["unknown"] = rules.unknown
        if overrides:
            opts = SceneLoadOptions.from_dict({**opts.to_dict(), **overrides})
    except ValueError as err:
        raise SceneLoadError(f"{path}: {err}", "invalid") from err
    if rules is not None:
        object.__setattr__(opts, "_table", ClassTable(names=rules).extended(opts.class_map))
    suffix = path.suffix.lower()
    if not path.exists():
        raise SceneLoadError(f"{path}: file not found", "missing")
    if path.is_dir() and detect_format(path) != "replica":
        raise SceneLoadError(
            f"{path}: is a folder but not a Replica scene (no habitat/mesh_semantic.ply)", "unsupported"
        )
    if path.is_file() and suffix not in SUPPORTED_SUFFIXES and suffix != ".json":
        raise SceneLoadError(
            f"{path}: unsupported scene file type {suffix!r}; supported: {SUPPORTED_SUFFIXES}", "unsupported"
        )
    own = suffix == ".json" or _is_own_format(path)
    if own and (opts.up_axis not in (None, "y") or opts.unit_scale != 1.0):
        raise SceneLoadError(
            f"{path}: a saved gpocc scene is already in world units; drop up_axis / unit_scale", "invalid"
        )
    try:
        if own:
            return load_scene(path)
        if path.is_file():
            check_not_truncated(path)
        scene = _load(path, opts, label_map)
    except SceneLoadError:
        raise
    except ValueError as err:  # the scene's own checks (NaN vertices, extent, options): name the file
        raise SceneLoadError(f"{path}: {err}", "invalid") from err
    warn_missing_structure(scene, path)
    return scene


def _load(path: Path, opts: SceneLoadOptions, label_map: Mapping[int, int] | None) -> SemanticScene:
    fmt = detect_format(path) if opts.format == "auto" else opts.format
    if fmt == "geometry":
        return load_unlabelled(path, opts, opts.up_axis)
    try:
        return _load_labelled(path, fmt, opts, label_map)
    except SceneLoadError as err:
        if err.reason != "unlabelled" or opts.unlabelled == "error" or fmt in ("replica", "hm3d", "mp3d"):
            raise
    return load_unlabelled(path, opts, opts.up_axis)


__all__ = [
    "DEFAULT_RULES",
    "MPCAT40_TO_CLASS",
    "NYU40_TO_CLASS",
    "SCENE_FORMATS",
    "SUPPORTED_SUFFIXES",
    "AxisOptions",
    "ClassTable",
    "NameRules",
    "SceneLoadError",
    "SceneLoadOptions",
    "UnknownPolicy",
    "UpAxis",
    "detect_format",
    "load_labeled_ply",
    "load_mesh_scene",
    "load_scene_file",
]
