"""Headless rendering (pyrender, EGL by default): RGB, z-depth and class-label images."""

from gpocc_env.render.config import RenderBackend, RenderConfig, RenderPlatform
from gpocc_env.render.renderer import RenderMode, RenderResult, SceneRenderer

__all__ = ["RenderBackend", "RenderConfig", "RenderMode", "RenderPlatform", "RenderResult", "SceneRenderer"]
