"""Scenes: the semantic scene type, the procedural generator, file loaders and bundled scenes."""

from gpocc_env.scenes.scene import PartKind, ScenePart, SemanticScene

__all__ = ["PartKind", "ScenePart", "SemanticScene"]
