"""Seeded procedural generator of furnished indoor scenes (1-4 rooms, 11 classes)."""

from gpocc_env.scenes.procedural.config import GeneratorConfig
from gpocc_env.scenes.procedural.splits import SPLITS, generate_scene, scene_for_split

__all__ = ["SPLITS", "GeneratorConfig", "generate_scene", "scene_for_split"]
