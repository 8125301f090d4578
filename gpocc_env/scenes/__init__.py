"""Scenes: the semantic scene type, the procedural generator, file loaders and bundled scenes.

Entry points: :func:`generate_scene` / :func:`scene_for_split` (procedural, seeded), :func:`save_scene`
/ :func:`load_scene` (GLB + JSON sidecar), :func:`load_scene_file` (GLB / glTF / OBJ / PLY made
elsewhere, and the ScanNet, Replica, HM3D-Semantics and Matterport3D layouts; :class:`SceneLoadOptions`), :func:`load_bundled_scene` (``assets/scenes``) and :func:`resolve_scene` (any of these).
"""

from gpocc_env.scenes.bundled import list_bundled_scenes, load_bundled_scene
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.io import load_scene, save_scene
from gpocc_env.scenes.loaders import NameRules, SceneLoadOptions, load_scene_file
from gpocc_env.scenes.procedural import SPLITS, GeneratorConfig, generate_scene, scene_for_split
from gpocc_env.scenes.resolve import check_scene_spec, resolve_scene
from gpocc_env.scenes.scene import PartKind, ScenePart, SemanticScene

__all__ = [
    "SPLITS",
    "GeneratorConfig",
    "NameRules",
    "PartKind",
    "SceneLoadError",
    "SceneLoadOptions",
    "ScenePart",
    "SemanticScene",
    "check_scene_spec",
    "generate_scene",
    "list_bundled_scenes",
    "load_bundled_scene",
    "load_scene",
    "load_scene_file",
    "resolve_scene",
    "save_scene",
    "scene_for_split",
]
