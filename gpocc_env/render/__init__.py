"""Headless rendering (pyrender, EGL by default): RGB, z-depth and class-label images."""

from gpocc_env.render.config import RenderConfig, RenderPlatform
from gpocc_env.render.renderer import RenderMode, RenderResult, SceneRenderer

__all__ = ["RenderConfig", "RenderMode", "RenderPlatform", "RenderResult", "SceneRenderer"]
