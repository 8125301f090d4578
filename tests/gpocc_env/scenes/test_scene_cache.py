"""The one scene cache: a spec resolves once while its scene is alive; caches keep only their last ``size``."""

from __future__ import annotations

import gc
import weakref

import pytest

from gpocc_env.scenes.cache import SceneCache


def test_a_spec_resolves_once_and_is_shared_by_every_cache_while_alive(monkeypatch):
    from gpocc_env.scenes import resolve as resolve_module

    calls = []
    real = resolve_module.resolve_scene
    monkeypatch.setattr(
        resolve_module, "resolve_scene", lambda spec, options=None: calls.append(spec) or real(spec, options)
    )
    a, b = SceneCache(size=1), SceneCache(size=1)
    scene = a.get("seed:7")
    assert b.get("seed:7") is scene and a.get("seed:7") is scene and calls == ["seed:7"]
    assert a.get("seed:7", {"unit_scale": 2.0}) is not scene  # other loader options: another entry
    ref = weakref.ref(scene)
    del scene
    a.clear()  # a also dropped it when the options' entry came in: size 1
    b.clear()
    gc.collect()
    assert ref() is None  # nobody keeps it: freed, not held by the registry


def test_a_cache_keeps_its_last_size_scenes_alive():
    cache = SceneCache(size=2)
    refs = [weakref.ref(cache.get(f"seed:{i}")) for i in (11, 12, 13)]
    gc.collect()
    assert refs[0]() is None and refs[1]() is not None and refs[2]() is not None
    with pytest.raises(ValueError, match="size must be >= 1"):
        SceneCache(size=0)
