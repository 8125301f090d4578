"""Headless rendering (pyrender, EGL by default): RGB, z-depth and class-label images.

The configs are imported eagerly (they are plain dataclasses: ``gpocc_env.envs.config`` takes the
rig from here); the renderer and its GL modules only when one of their names is first used.
"""

from __future__ import annotations

from typing import Any

from gpocc_env.render.config import CameraConfig, RenderBackend, RenderConfig, RenderPlatform

_RENDERER_NAMES = ("RenderMode", "RenderResult", "SceneRenderer")


def __getattr__(name: str) -> Any:
    if name in _RENDERER_NAMES:
        from gpocc_env.render import renderer

        return getattr(renderer, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CameraConfig",
    "RenderBackend",
    "RenderConfig",
    "RenderMode",
    "RenderPlatform",
    "RenderResult",
    "SceneRenderer",
]
