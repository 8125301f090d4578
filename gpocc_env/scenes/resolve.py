"""Turn a scene specification (object, bundled name, file path, ``split:index``) into a scene."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gpocc_env.scenes.bundled import list_bundled_scenes, load_bundled_scene
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders import SUPPORTED_SUFFIXES, SceneLoadOptions, detect_format, load_scene_file
from gpocc_env.scenes.procedural import SPLITS, generate_scene, scene_for_split
from gpocc_env.scenes.scene import SemanticScene

_SPLIT_SPEC = re.compile(r"^(?P<split>[a-z]+):(?P<index>\d+)$")
_SEED_SPEC = re.compile(r"^seed:(?P<seed>\d+)$")


def resolve_scene(
    spec: SemanticScene | str | Path, options: SceneLoadOptions | Mapping[str, Any] | None = None
) -> SemanticScene:
    """The scene ``spec`` names.

    Args:
        spec: A :class:`SemanticScene` (returned as is); a bundled scene name (``"studio"``);
            ``"<split>:<index>"`` for a procedural scene of a split (``"train:42"``);
            ``"seed:<n>"`` for a procedural scene of any seed; or a path to a scene file
            (``.glb`` / ``.gltf`` / ``.obj`` / ``.ply``, a Replica scene folder, or a saved scene's ``.json``).
        options: How a scene file is read (:class:`~gpocc_env.scenes.loaders.SceneLoadOptions` or its
            dict); only files use them.

    Raises:
        SceneLoadError: A file that is missing, unreadable, unlabelled or implausible (``reason`` says which).
        ValueError: ``spec`` is none of these; the message lists the valid choices.
    """
    if isinstance(spec, SemanticScene):
        return spec
    kind, value = _classify(spec)
    if kind == "split":
        split, index = value
        return scene_for_split(split, index)
    if kind == "seed":
        return generate_scene(value)
    if kind == "bundled":
        return load_bundled_scene(value)
    return load_scene_file(value, options=options)


def check_scene_spec(spec: SemanticScene | str | Path) -> None:
    """Raise the error :func:`resolve_scene` would for a spec that names no scene, building nothing.

    A split index out of range, an unknown name or a missing file fail here (cheap: no scene is
    generated or read), so that an env given a bad scene fails when it is made, not at its first reset.
    A path with a scene file's suffix that does not exist is a :class:`SceneLoadError` (``"missing"``).
    """
    if not isinstance(spec, SemanticScene):
        _classify(spec)


def _classify(spec: str | Path) -> tuple[str, object]:
    """``("split", (split, index))``, ``("seed", n)``, ``("bundled", name)`` or ``("file", path)``."""
    if not isinstance(spec, str | Path):
        raise ValueError(
            f"resolve_scene: expected a SemanticScene, a name or a path, got {type(spec).__name__}"
        )
    text = str(spec)
    ranges = ", ".join(f"{name}:0..{len(r) - 1}" for name, r in SPLITS.items())
    if isinstance(spec, str):
        match = _SPLIT_SPEC.match(text)
        if match and match["split"] in SPLITS:
            index = int(match["index"])
            if index >= len(SPLITS[match["split"]]):
                raise ValueError(
                    f"resolve_scene: {text!r} is past the end of the {match['split']} split ({ranges})"
                )
            return "split", (match["split"], index)
        match = _SEED_SPEC.match(text)
        if match:
            return "seed", int(match["seed"])
        if text in list_bundled_scenes():
            return "bundled", text
    path = Path(text)
    looks_like_file = path.suffix.lower() in (*SUPPORTED_SUFFIXES, ".json")
    if looks_like_file and path.is_file():
        return "file", path
    if path.is_dir() and detect_format(path) == "replica":
        return "file", path
    if looks_like_file:
        raise SceneLoadError(f"{path}: file not found", "missing")
    raise ValueError(
        f"resolve_scene: cannot make a scene of {text!r}. Valid: a bundled name {list_bundled_scenes()}; "
        f"'<split>:<index>' ({ranges}); 'seed:<n>'; or an existing file ending in "
        f"{', '.join((*SUPPORTED_SUFFIXES, '.json'))}"
    )
