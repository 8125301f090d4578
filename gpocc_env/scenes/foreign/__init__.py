"""Foreign scenes: hand-built rooms that no procedural seed makes, held out from every training set.

The rooms are written in code from trimesh primitives (:mod:`.rooms`) and shipped as GLB files in
``assets/scenes/foreign/`` (``scripts/make_foreign_scenes.py`` writes them); :func:`foreign_scene`
loads the files, so the evaluation on them also goes through the scene file loader.
"""

from __future__ import annotations

from pathlib import Path

from assets import ASSETS_DIR, asset_path
from gpocc_env.scenes.foreign.rooms import FOREIGN_ROOMS, build_foreign_room
from gpocc_env.scenes.io import load_scene, save_scene
from gpocc_env.scenes.scene import SemanticScene

FOREIGN_DIR = ASSETS_DIR / "scenes" / "foreign"
FOREIGN_SCENES: tuple[str, ...] = FOREIGN_ROOMS

__all__ = ["FOREIGN_DIR", "FOREIGN_SCENES", "build_foreign_room", "foreign_scene", "write_foreign_scenes"]


def foreign_scene(index: int) -> SemanticScene:
    """The ``index``-th foreign scene (:data:`FOREIGN_SCENES` order), loaded from its shipped GLB."""
    if not 0 <= index < len(FOREIGN_SCENES):
        raise ValueError(f"foreign_scene: index {index} out of range (0..{len(FOREIGN_SCENES) - 1})")
    return load_scene(asset_path("scenes", "foreign", f"{FOREIGN_SCENES[index]}.glb"))


def write_foreign_scenes(out_dir: str | Path = FOREIGN_DIR) -> list[Path]:
    """Build every foreign room and save it as ``<name>.glb`` + ``<name>.json`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in FOREIGN_SCENES:
        glb, _ = save_scene(build_foreign_room(name), out / name)
        paths.append(glb)
    return paths
