"""Which class a voxel gets when several parts claim it.

Rule: the smaller, more specific thing wins. A vase on a table, a TV on a cabinet, a window in a
wall, a chair pushed under a table, a wall standing on the floor slab: the voxel takes the class of
the thing a person would name when pointing at it. Unknown parts (255) lose to every known class.

Highest first: objects > tvs > chair > table > sofa > bed > furniture > window > wall > floor >
ceiling > unknown (255).
"""

from __future__ import annotations

import numpy as np

from gpocc_env.core.classes import IGNORE, ClassId

# Ascending priority: later entries overwrite earlier ones.
PRIORITY_ASCENDING: tuple[int, ...] = (
    IGNORE,
    int(ClassId.CEILING),
    int(ClassId.FLOOR),
    int(ClassId.WALL),
    int(ClassId.WINDOW),
    int(ClassId.FURNITURE),
    int(ClassId.BED),
    int(ClassId.SOFA),
    int(ClassId.TABLE),
    int(ClassId.CHAIR),
    int(ClassId.TVS),
    int(ClassId.OBJECTS),
)

_RANK = np.zeros(256, dtype=np.int64)
for _rank, _cid in enumerate(PRIORITY_ASCENDING, start=1):
    _RANK[_cid] = _rank
_RANK.setflags(write=False)


def priority_rank(class_id: int) -> int:
    """Rank of ``class_id`` (higher wins); 0 for empty."""
    return int(_RANK[int(class_id)])


def resolve_claims(num_voxels: int, claims: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """Labels of ``num_voxels`` voxels from ``(class_id, flat voxel indices)`` claims.

    Args:
        num_voxels: Length of the returned label array.
        claims: Each part's class and the flat indices of the voxels it occupies.

    Returns:
        ``[num_voxels]`` uint8 labels, 0 where nobody claims, else the highest-priority claimant.
    """
    labels = np.zeros(num_voxels, dtype=np.uint8)
    for class_id, idx in sorted(claims, key=lambda c: priority_rank(c[0])):  # stable: file order on ties
        labels[idx] = class_id
    return labels
