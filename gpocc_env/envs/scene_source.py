"""Where an episode's scene comes from: a fixed scene, a per-reset option, or a draw from a split.

Scenes are built once and kept (a :class:`gpocc_env.scenes.cache.SceneCache`, the project's one scene
cache): drawing index 17 of the train split twice reuses the scene object, so its navigation grid,
voxel ground truth and renderer geometry are not rebuilt.
"""

from __future__ import annotations

import logging
import weakref
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.scenes.cache import SceneCache
from gpocc_env.scenes.scene import SemanticScene

logger = logging.getLogger(__name__)

SceneSpec = SemanticScene | str


@dataclass(frozen=True)
class SceneGroundTruth:
    """A scene's voxel ground truth: the world-aligned scene grid and its class ids ``[X, Y, Z]`` uint8."""

    grid: VoxelGridSpec
    labels: np.ndarray


class SceneSource:
    """Resolves scene specs and draws split scenes (see the module docstring).

    Args:
        fixed: The env's fixed scene (``ExploreConfig.scene``), or None to draw from ``split``.
        split: ``"train"``, ``"val"`` or ``"test"``.
        pool: Draw among the first ``pool`` scenes of the split only (None: all of it).
        cache_size: How many resolved scenes to keep (raised to ``pool`` up to 16).
        options: How scene files are read (``ExploreConfig.scene_options``: a
            :class:`~gpocc_env.scenes.loaders.SceneLoadOptions` dict), checked here.

    Raises:
        SceneLoadError: ``fixed`` is a scene file that does not exist (``reason="missing"``).
        ValueError: ``fixed`` names no scene (an unknown name, an index past the end of a split) or
            ``options`` has unknown keys: checked here, without building anything, so that the env
            fails when it is made.
    """

    def __init__(
        self,
        fixed: SceneSpec | None,
        split: str,
        pool: int | None = None,
        cache_size: int = 4,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        self.options = check_scene_options(options)
        if isinstance(fixed, str):
            from gpocc_env.scenes import SceneLoadError, check_scene_spec  # lazy: the loaders are heavy

            try:
                check_scene_spec(fixed)
            except SceneLoadError:
                raise  # keeps its class and reason (missing, unreadable, ...)
            except ValueError as err:
                raise ValueError(f"unknown scene {fixed!r}: {err}") from err
        self.fixed = fixed
        self.split = split
        self.pool = pool
        self.cache_size = max(cache_size, min(pool or 0, 16))
        self._cache = SceneCache(self.cache_size)

    def get(
        self,
        rng: np.random.Generator,
        option: SceneSpec | None = None,
        scene_options: Mapping[str, Any] | None = None,
    ) -> SemanticScene:
        """The scene of the next episode: ``option`` if given, else the fixed scene, else a split draw.

        ``scene_options`` (a reset's) replace the env's loader options for this scene.
        """
        spec = option if option is not None else self.fixed
        if spec is None:
            spec = f"{self.split}:{self._draw_index(rng)}"
        options = self.options if scene_options is None else check_scene_options(scene_options)
        return self.resolve(spec, options)

    def resolve(self, spec: SceneSpec, options: Mapping[str, Any] | None = None) -> SemanticScene:
        if isinstance(spec, SemanticScene):
            return spec
        if not isinstance(spec, str):
            raise TypeError(
                f"scene must be a SemanticScene or a bundled name / file path / 'split:index' string, "
                f"got {type(spec).__name__}"
            )
        options = self.options if options is None else options
        from gpocc_env.scenes import SceneLoadError

        try:
            return self._cache.get(spec, options)
        except SceneLoadError:
            raise  # keeps its class and reason (missing, unreadable, unlabelled, implausible)
        except (FileNotFoundError, KeyError, ValueError) as err:
            raise ValueError(f"unknown scene {spec!r}: {err}") from err

    def _draw_index(self, rng: np.random.Generator) -> int:
        from gpocc_env.scenes import SPLITS

        n = len(SPLITS[self.split])
        return int(rng.integers(min(n, self.pool) if self.pool else n))


def check_scene_options(options: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """``options`` as a plain dict after checking them as ``SceneLoadOptions`` (unknown keys, bad values)."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(f"scene_options must be a mapping or None, got {type(options).__name__}")
    from gpocc_env.scenes.loaders import SceneLoadOptions  # lazy: the loaders are heavy

    return SceneLoadOptions.from_dict(options).to_dict()


# Keyed by id(scene); an entry holds only a weak reference to its scene and is dropped when the scene
# dies, so the cache never keeps a closed env's scenes (meshes, rasters, labels) alive.
_GT_CACHE: OrderedDict[int, tuple[weakref.ref[SemanticScene], float, SceneGroundTruth]] = OrderedDict()
_GT_CACHE_SIZE = 16


def _drop_ground_truth(key: int) -> None:
    _GT_CACHE.pop(key, None)


def scene_ground_truth(scene: SemanticScene, voxel_size: float) -> SceneGroundTruth:
    """The voxel ground truth of ``scene`` (``gpocc_env.voxels.voxelize_scene``), cached while ``scene`` lives."""
    key = id(scene)
    hit = _GT_CACHE.get(key)
    if hit is not None and hit[0]() is scene and hit[1] == voxel_size:
        _GT_CACHE.move_to_end(key)
        return hit[2]
    from gpocc_env.voxels import voxelize_scene

    occ = voxelize_scene(scene, voxel_size=voxel_size)
    gt = SceneGroundTruth(occ.grid, np.asarray(occ.labels, dtype=np.uint8))
    if gt.labels.shape != gt.grid.shape:
        raise RuntimeError(
            f"voxelize_scene returned labels {gt.labels.shape} for a grid of shape {gt.grid.shape}"
        )
    if hit is None or hit[0]() is not scene:
        weakref.finalize(scene, _drop_ground_truth, key)
    _GT_CACHE[key] = (weakref.ref(scene), voxel_size, gt)
    _GT_CACHE.move_to_end(key)
    while len(_GT_CACHE) > _GT_CACHE_SIZE:
        _GT_CACHE.popitem(last=False)
    return gt
