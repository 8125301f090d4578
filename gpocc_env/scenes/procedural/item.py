"""What a furniture builder returns: labelled meshes in the item's local frame, plus its footprint.

Local frame: origin at the centre of the footprint on the floor (z = 0), width along x, depth along
y, the item's front facing +y (its back goes against a wall), z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpocc_env.scenes.procedural.primitives import Geom
from gpocc_env.scenes.scene import PartKind


@dataclass
class ItemObject:
    """One object instance of an item (a table, or one of the chairs around it)."""

    name: str
    class_id: int
    kind: PartKind
    meshes: list[tuple[str, Geom]]

    def transformed(self, transform: np.ndarray) -> ItemObject:
        """A copy with every mesh moved by the ``[4, 4]`` rigid ``transform``."""
        moved = [(part_name, geom.transformed(transform)) for part_name, geom in self.meshes]
        return ItemObject(self.name, self.class_id, self.kind, moved)


@dataclass(frozen=True)
class Surface:
    """A horizontal rectangle ``[x0, x1] x [y0, y1]`` at height ``z`` where small objects may stand.

    ``clearance`` is the free height above it (a shelf board below the next one).
    """

    x0: float
    y0: float
    x1: float
    y1: float
    z: float
    clearance: float = 0.5


@dataclass
class Item:
    """A placeable piece: one or more objects, its footprint and the surfaces on it.

    Attributes:
        name: Item name (``"bed"``, ``"dining_set"``).
        width: Footprint extent along local x.
        depth: Footprint extent along local y.
        height: Top of the item above the floor (windows behind taller items are avoided).
        objects: The object instances.
        surfaces: Tops / boards in the local frame where small objects may be put.
    """

    name: str
    width: float
    depth: float
    height: float
    objects: list[ItemObject]
    surfaces: list[Surface] = field(default_factory=list)
