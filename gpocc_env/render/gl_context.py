"""Process-safe ownership of a pyrender offscreen context.

Two pyrender behaviours make the obvious code unsafe, and this module is where they are handled:

- ``OffscreenRenderer.delete()`` calls ``eglTerminate`` on the EGL display, which is shared by every
  context on the device in the process: deleting one renderer kills all the others. We destroy
  only our own context (:func:`release_offscreen`).
- A child forked after Mesa's llvmpipe started its rasterizer threads deadlocks in its first GL
  call; :func:`ensure_platform` therefore asks for no threads (``LP_NUM_THREADS=0``) unless the
  user set the variable.
- After ``fork`` a child inherits the parent's context handles, which it must never call into (its
  GL state lives in the parent). Touching them, even from a ``__del__`` at garbage collection, can
  crash the child. Inherited objects are *abandoned*: their delete hooks are replaced by no-ops and
  they are kept referenced so nothing ever finalises them (:func:`abandon_offscreen`).
"""

from __future__ import annotations

import logging
import os
from typing import Any

from gpocc_env.render.config import RenderPlatform

logger = logging.getLogger(__name__)

# Inherited (forked) contexts: kept alive forever so no destructor calls into foreign GL state.
_ABANDONED: list[Any] = []
# Process that first created a context, and whether Mesa's llvmpipe runs rasterizer threads there.
_FIRST_CONTEXT: dict[str, Any] = {"pid": None, "threaded_llvmpipe": False}


def ensure_platform(platform: RenderPlatform, llvmpipe_threads: int = 0) -> str:
    """Set ``PYOPENGL_PLATFORM`` (and Mesa's ``LP_NUM_THREADS``) when unset; return the platform in effect.

    PyOpenGL binds to the variable at its first import, so an already-set variable wins (with a
    warning when it disagrees with the config).
    """
    os.environ.setdefault("LP_NUM_THREADS", str(int(llvmpipe_threads)))
    current = os.environ.setdefault("PYOPENGL_PLATFORM", platform)
    if current != platform:
        logger.warning(
            "PYOPENGL_PLATFORM=%s is set in the environment; RenderConfig.platform=%r is ignored",
            current,
            platform,
        )
    return current


def create_offscreen(width: int, height: int, platform: RenderPlatform, llvmpipe_threads: int = 0) -> Any:
    """A new ``pyrender.OffscreenRenderer`` of ``width`` x ``height``."""
    ensure_platform(platform, llvmpipe_threads)
    pid = os.getpid()
    if _FIRST_CONTEXT["pid"] not in (None, pid) and _FIRST_CONTEXT["threaded_llvmpipe"]:
        # Mesa state was inherited through fork from a process whose llvmpipe had started threads:
        # the first GL call here would deadlock. Fail loudly instead.
        raise RuntimeError(
            f"process {pid} was forked from process {_FIRST_CONTEXT['pid']} after it rendered with "
            f"threaded llvmpipe (LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS')}); GL in this child "
            "would deadlock. Use the 'spawn' or 'forkserver' start method, render first in the child, "
            "or leave LP_NUM_THREADS unset (RenderConfig.llvmpipe_threads=0)."
        )
    import pyrender  # lazy: PYOPENGL_PLATFORM must be set before OpenGL is first imported

    offscreen = pyrender.OffscreenRenderer(viewport_width=width, viewport_height=height)
    if _FIRST_CONTEXT["pid"] != pid:
        _FIRST_CONTEXT["pid"] = pid
        _FIRST_CONTEXT["threaded_llvmpipe"] = _is_threaded_llvmpipe()
    return offscreen


def _is_threaded_llvmpipe() -> bool:
    """Whether the current context is Mesa's llvmpipe with rasterizer threads."""
    try:
        from OpenGL.GL import GL_RENDERER, glGetString

        name = (glGetString(GL_RENDERER) or b"").decode(errors="replace")
    except Exception:  # no current context: assume the safe answer
        return False
    return "llvmpipe" in name and os.environ.get("LP_NUM_THREADS", "") != "0"


def _neuter(offscreen: Any) -> None:
    """Replace every finaliser hook of ``offscreen`` with a no-op (it must never touch GL again)."""

    def noop() -> None:
        return None

    renderer = getattr(offscreen, "_renderer", None)
    platform = getattr(offscreen, "_platform", None)
    offscreen.delete = noop
    if renderer is not None:
        renderer.delete = noop
    if platform is not None:
        platform.delete_context = noop


def abandon_offscreen(offscreen: Any) -> None:
    """Drop a renderer inherited from a parent process without calling into it."""
    _neuter(offscreen)
    _ABANDONED.append(offscreen)


def release_offscreen(offscreen: Any) -> None:
    """Free the GL resources of ``offscreen`` and destroy its context, leaving the display alive."""
    platform = getattr(offscreen, "_platform", None)
    renderer = getattr(offscreen, "_renderer", None)
    if platform is None:
        return
    try:
        platform.make_current()
        if renderer is not None:
            renderer.delete()
        if hasattr(platform, "_egl_context"):
            from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

            display, context = platform._egl_display, platform._egl_context
            eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
            if context is not None:
                eglDestroyContext(display, context)
            platform._egl_context = None
        else:
            platform.delete_context()
    except Exception as err:  # freeing is best effort; a failure must not mask the caller's work
        logger.warning("releasing the GL context failed: %s", err)
    finally:
        _neuter(offscreen)
        offscreen._renderer = None
        offscreen._platform = None
