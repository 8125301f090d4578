"""The renderer in forked and spawned worker processes (lazy, per-process GL contexts)."""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle

import numpy as np
import pytest

from gpocc_env.core.camera import pose_from_yaw_pitch
from gpocc_env.render import SceneRenderer
from gpocc_env.render.demo_room import box_room_scene

POSE = pose_from_yaw_pitch([2.5, 2.0, 1.3], 0.7, -0.1)


def _render_depth(renderer: SceneRenderer) -> np.ndarray:
    return renderer.render(POSE, ("depth",)).depth


def _child_renders(renderer: SceneRenderer, queue) -> None:
    try:
        queue.put(("ok", _render_depth(renderer)))
    except Exception as err:  # report, do not hang the parent
        queue.put(("error", repr(err)))


def _run_in(ctx_name: str, renderer: SceneRenderer) -> np.ndarray:
    ctx = mp.get_context(ctx_name)
    queue = ctx.Queue()
    proc = ctx.Process(target=_child_renders, args=(renderer, queue))
    proc.start()
    status, payload = queue.get(timeout=120)
    proc.join(timeout=60)
    assert status == "ok", payload
    assert proc.exitcode == 0
    return payload


@pytest.fixture(scope="module")
def renderer():
    r = SceneRenderer(box_room_scene())
    yield r
    r.close()


def test_forked_child_renders_with_its_own_context(renderer):
    parent = _render_depth(renderer)  # the parent's context exists before the fork
    child = _run_in("fork", renderer)
    np.testing.assert_array_equal(child, parent)
    np.testing.assert_array_equal(_render_depth(renderer), parent)  # the parent's context still works


def test_gl_context_knows_whether_llvmpipe_is_threaded(renderer):
    from gpocc_env.render import gl_context

    _render_depth(renderer)
    assert gl_context._FIRST_CONTEXT["pid"] == os.getpid()
    # This test process renders single-threaded (the default), so forked children are safe.
    assert gl_context._FIRST_CONTEXT["threaded_llvmpipe"] is False


def test_spawned_child_renders_from_a_pickled_renderer(renderer):
    parent = _render_depth(renderer)
    assert renderer._gl is not None
    assert pickle.loads(pickle.dumps(renderer))._gl is None  # no GL state crosses processes
    child = _run_in("spawn", renderer)
    np.testing.assert_array_equal(child, parent)
