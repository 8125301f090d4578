"""Turn a scene specification (object, bundled name, file path, ``split:index``) into a scene."""

from __future__ import annotations

import re
from pathlib import Path

from gpocc_env.scenes.bundled import list_bundled_scenes, load_bundled_scene
from gpocc_env.scenes.loaders import SUPPORTED_SUFFIXES, load_scene_file
from gpocc_env.scenes.procedural import SPLITS, generate_scene, scene_for_split
from gpocc_env.scenes.scene import SemanticScene

_SPLIT_SPEC = re.compile(r"^(?P<split>[a-z]+):(?P<index>\d+)$")
_SEED_SPEC = re.compile(r"^seed:(?P<seed>\d+)$")


def resolve_scene(spec: SemanticScene | str | Path) -> SemanticScene:
    """The scene ``spec`` names.

    Args:
        spec: A :class:`SemanticScene` (returned as is); a bundled scene name (``"studio"``);
            ``"<split>:<index>"`` for a procedural scene of a split (``"train:42"``);
            ``"seed:<n>"`` for a procedural scene of any seed; or a path to a scene file
            (``.glb`` / ``.gltf`` / ``.obj`` / ``.ply``, or a saved scene's ``.json``).

    Raises:
        ValueError: ``spec`` is none of these; the message lists the valid choices.
    """
    if isinstance(spec, SemanticScene):
        return spec
    if not isinstance(spec, str | Path):
        raise ValueError(
            f"resolve_scene: expected a SemanticScene, a name or a path, got {type(spec).__name__}"
        )
    text = str(spec)
    if isinstance(spec, str):
        match = _SPLIT_SPEC.match(text)
        if match and match["split"] in SPLITS:
            return scene_for_split(match["split"], int(match["index"]))
        match = _SEED_SPEC.match(text)
        if match:
            return generate_scene(int(match["seed"]))
        if text in list_bundled_scenes():
            return load_bundled_scene(text)
    path = Path(text)
    if path.suffix.lower() in (*SUPPORTED_SUFFIXES, ".json") and path.is_file():
        return load_scene_file(path)
    ranges = ", ".join(f"{name}:0..{len(r) - 1}" for name, r in SPLITS.items())
    raise ValueError(
        f"resolve_scene: cannot make a scene of {text!r}. Valid: a bundled name {list_bundled_scenes()}; "
        f"'<split>:<index>' ({ranges}); 'seed:<n>'; or an existing file ending in "
        f"{', '.join((*SUPPORTED_SUFFIXES, '.json'))}"
    )
