"""The semantic scene: meshes with a class on every part (world frame, z up, metres)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import trimesh

from gpocc_env.core.classes import IGNORE, ClassSetName, class_names, num_classes
from gpocc_env.core.limits import MAX_OUTDOOR_SCENE_EXTENT_M, MAX_SCENE_EXTENT_M, check_extent

PartKind = Literal["solid", "shell"]


@dataclass
class ScenePart:
    """One labelled piece of geometry.

    Attributes:
        mesh: Triangle mesh in the world frame (z up, metres); may carry vertex colours or a texture.
        class_id: Occupancy class, 1..11 (docs/architecture.md), or 255 for unknown.
        instance_id: Object instance; the parts of one object (a table top and its legs) share it.
        kind: ``"solid"`` parts are filled when voxelized (furniture, objects); ``"shell"`` parts are
            voxelized as surfaces only (walls, floor, ceiling, windows).
        name: Free-form name (from the generator or the source file's node name).
        class_set: Which class set ``class_id`` belongs to (:mod:`gpocc_env.core.classes`): ``"indoor"``
            (1..11, the default) or ``"outdoor"`` (1..16, the street scenes).
    """

    mesh: trimesh.Trimesh
    class_id: int
    instance_id: int
    kind: PartKind
    name: str = ""
    class_set: ClassSetName = "indoor"

    def __post_init__(self) -> None:
        top = num_classes(self.class_set) - 1
        if not (1 <= self.class_id <= top or self.class_id == IGNORE):
            raise ValueError(
                f"ScenePart {self.name!r}: class_id must be 1..{top} or 255 ({self.class_set} classes), "
                f"got {self.class_id}"
            )
        if self.kind not in ("solid", "shell"):
            raise ValueError(f"ScenePart {self.name!r}: kind must be 'solid' or 'shell', got {self.kind!r}")
        if len(self.mesh.faces) == 0:
            raise ValueError(f"ScenePart {self.name!r}: mesh has no faces")
        vertices = np.asarray(self.mesh.vertices)
        finite = np.isfinite(vertices).all(axis=1)
        if not finite.all():
            bad = np.flatnonzero(~finite)
            raise ValueError(
                f"ScenePart {self.name!r}: {len(bad)} of its {len(vertices)} vertices hold NaN or inf, the "
                f"first is vertex {int(bad[0])} = {vertices[bad[0]].tolist()}; fix or remove them in the source"
            )

    @property
    def class_name(self) -> str:
        names = class_names(self.class_set)
        return names[self.class_id] if self.class_id < len(names) else "unknown"


@dataclass
class SemanticScene:
    """An indoor scene whose every part carries a class.

    Attributes:
        parts: The labelled meshes.
        floor_polygons: Navigable floor region as a list of simple polygons, each ``[M, 2]`` world
            xy (counter-clockwise); furniture footprints are not subtracted (the agent's collision
            check handles them).
        floor_z: World height of the floor, metres.
        name: Scene name (``"proc-train-00042"``, a file stem, ...).
        metadata: Free-form JSON-serialisable facts (generator seed, room sizes, source file).
    """

    parts: list[ScenePart]
    floor_polygons: list[np.ndarray]
    floor_z: float = 0.0
    name: str = "scene"
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError(f"SemanticScene {self.name!r}: has no parts")
        self.floor_polygons = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.floor_polygons]
        # Here, before any grid or raster is sized from the bounds (gpocc_env.core.limits).
        bounds = self.bounds
        try:
            outdoor = any(p.class_set == "outdoor" for p in self.parts)
            limit = MAX_OUTDOOR_SCENE_EXTENT_M if outdoor else MAX_SCENE_EXTENT_M
            check_extent(bounds[0], bounds[1], f"SemanticScene {self.name!r}", limit)
        except ValueError as err:
            raise ValueError(f"{err}; farthest parts: {self._extreme_parts(bounds)}") from None

    @property
    def bounds(self) -> np.ndarray:
        """``[2, 3]`` min / max corner of all geometry, world."""
        lo = np.min([p.mesh.bounds[0] for p in self.parts], axis=0)
        hi = np.max([p.mesh.bounds[1] for p in self.parts], axis=0)
        return np.stack([lo, hi])

    def _extreme_parts(self, bounds: np.ndarray) -> str:
        """The parts reaching the two ends of the longest side of ``bounds`` (where a stray vertex is)."""
        axis = int(np.argmax(bounds[1] - bounds[0]))
        low = min(self.parts, key=lambda p: p.mesh.bounds[0, axis])
        high = max(self.parts, key=lambda p: p.mesh.bounds[1, axis])
        name = "xyz"[axis]
        return (
            f"{low.name!r} ({name} = {low.mesh.bounds[0, axis]:.6g}), "
            f"{high.name!r} ({name} = {high.mesh.bounds[1, axis]:.6g})"
        )

    def parts_of_class(self, class_id: int) -> list[ScenePart]:
        return [p for p in self.parts if p.class_id == class_id]

    def class_ids(self) -> set[int]:
        return {p.class_id for p in self.parts}

    def contains_xy(self, xy: np.ndarray) -> np.ndarray:
        """``[N, 2]`` world xy -> ``[N]`` bool: inside the navigable floor region."""
        from matplotlib.path import Path  # lazy: matplotlib is heavy to import

        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        inside = np.zeros(len(xy), dtype=bool)
        for poly in self.floor_polygons:
            inside |= Path(poly).contains_points(xy)
        return inside
