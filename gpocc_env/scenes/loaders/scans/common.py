"""Steps every scan reader shares: the file's frame to the world, the size check, unknown-label warnings."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np

from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.checks import check_plausible_size
from gpocc_env.scenes.loaders.common import AxisOptions
from gpocc_env.scenes.loaders.options import SceneLoadOptions

logger = logging.getLogger(__name__)

NEUTRAL_GREY = np.array([180, 180, 180], dtype=np.uint8)


def to_world(vertices: np.ndarray, path: Path, up_axis: str, options: SceneLoadOptions) -> np.ndarray:
    """``[V, 3]`` file coordinates -> world (z up, metres), refused when no indoor scene is that size."""
    if len(vertices) == 0:
        raise SceneLoadError(f"{path}: has no vertices; nothing to load", "unreadable")
    world = AxisOptions(up_axis, options.unit_scale).to_world(vertices)  # type: ignore[arg-type]
    finite = np.isfinite(world).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise SceneLoadError(
            f"{path}: {len(bad)} of its {len(world)} vertices hold NaN or inf, the first is vertex "
            f"{int(bad[0])} = {np.asarray(vertices)[bad[0]].tolist()}; fix or remove them in the file",
            "invalid",
        )
    check_plausible_size(np.stack([world.min(axis=0), world.max(axis=0)]), path, options.unit_scale)
    return world


def majority_of_three(values: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``[V]`` per-vertex values, ``[F, 3]`` faces -> ``[F]`` majority value (the first vertex's on a 3-way tie)."""
    a, b, c = (values[faces[:, i]] for i in range(3))
    return np.where((b == c) & (a != b), b, a)


def warn_unmapped(path: Path, what: str, unmapped: list, options: SceneLoadOptions) -> None:
    """Warn (log and ``warnings``) about labels the class table does not know and where they went."""
    if not unmapped:
        return
    target = "objects (11)" if options.unknown == "objects" else "unknown (255, ignored)"
    shown = unmapped[:30] + (["..."] if len(unmapped) > 30 else [])
    message = (
        f"{path}: {what} {shown} are not in the class table and became {target}; "
        "extend it with scene_options={'class_map': ...}"
    )
    logger.warning(message)
    warnings.warn(message, UserWarning, stacklevel=4)


def grey_colors(n: int) -> np.ndarray:
    """``[n, 3]`` uint8 neutral grey (RGB for a mesh whose only colours are its labels)."""
    return np.broadcast_to(NEUTRAL_GREY, (n, 3)).copy()
