"""Accumulates labelled parts and hands out instance ids while a scene is generated."""

from __future__ import annotations

from dataclasses import dataclass, field

from gpocc_env.scenes.procedural.primitives import Geom
from gpocc_env.scenes.scene import PartKind, ScenePart


@dataclass
class SceneBuilder:
    """Collects :class:`ScenePart` s; every :meth:`add` call is one object instance.

    Attributes:
        parts: The parts added so far, in order (the order is part of the byte-exact output).
        next_instance: Instance id the next object gets (ids start at 1).
    """

    parts: list[ScenePart] = field(default_factory=list)
    next_instance: int = 1

    def add(self, name: str, class_id: int, kind: PartKind, meshes: list[tuple[str, Geom]]) -> int:
        """Add one object made of named shapes (world frame), one part each; returns its instance id."""
        if not meshes:
            raise ValueError(f"SceneBuilder.add({name!r}): an object needs at least one mesh")
        instance = self.next_instance
        self.next_instance += 1
        for part_name, mesh in meshes:
            self.parts.append(ScenePart(mesh.to_trimesh(), class_id, instance, kind, f"{name}/{part_name}"))
        return instance
