"""The one cache of resolved scenes: a scene spec is generated or read once while its scene is in use.

A :class:`SceneCache` finds a scene by its spec (``"train:17"``, ``"studio"``, a file path) and loader
options, in two places:

- the process's registry of every resolved scene still alive (weak references, shared by every
  cache of the process): two envs, or an env and an agents' scene pool, that name the same scene get
  the same object, so the per-scene caches keyed by the object (voxel ground truth, navigation grid)
  are shared too;
- the cache's own LRU of the last ``size`` scenes it returned, which keeps them alive: an env keeps
  the scenes of its pool while it lives (``gpocc_env.envs.scene_source.SceneSource``), the agents'
  scene pools keep theirs for the whole process (``agents.env_factory.split_scene``).

A scene nobody keeps is freed with everything cached for it, as a closed env's scenes must be.
"""

from __future__ import annotations

import json
import threading
import weakref
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

from gpocc_env.scenes.scene import SemanticScene

_REGISTRY: weakref.WeakValueDictionary[tuple[str, str], SemanticScene] = weakref.WeakValueDictionary()
_LOCK = threading.Lock()


def scene_key(spec: str, options: Mapping[str, Any] | None = None) -> tuple[str, str]:
    """The cache key of a spec and its loader options (options as canonical JSON)."""
    return str(spec), json.dumps(dict(options or {}), sort_keys=True, default=str)


class SceneCache:
    """Resolves scene specs through the process's registry and keeps the last ``size`` alive.

    Args:
        size: Scenes this cache keeps alive (at least 1).
    """

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"SceneCache: size must be >= 1, got {size}")
        self.size = int(size)
        self._kept: OrderedDict[tuple[str, str], SemanticScene] = OrderedDict()

    def get(self, spec: str, options: Mapping[str, Any] | None = None) -> SemanticScene:
        """The scene of ``spec`` (``gpocc_env.scenes.resolve_scene``), resolved only when no live copy exists.

        Raises:
            What ``resolve_scene`` raises for a spec or file it cannot resolve.
        """
        key = scene_key(spec, options)
        scene = self._kept.get(key)
        if scene is None:
            with _LOCK:
                scene = _REGISTRY.get(key)
            if scene is None:
                from gpocc_env.scenes.resolve import (
                    resolve_scene,  # lazy: the generator and loaders are heavy
                )

                scene = resolve_scene(spec, options)
                with _LOCK:
                    _REGISTRY[key] = scene
        self._kept[key] = scene
        self._kept.move_to_end(key)
        while len(self._kept) > self.size:
            self._kept.popitem(last=False)
        return scene

    def clear(self) -> None:
        """Stop keeping any scene alive (the registry forgets them once nothing else holds them)."""
        self._kept.clear()
