"""Small, fast settings for the env tests: a hand-built room and 64 x 64 images."""

from __future__ import annotations

import gpocc_env  # noqa: F401  (registers the ids)
from tests.gpocc_env.agent.fake_scenes import box_room

SMALL_CAMERA = {"width": 64, "height": 64}


def small_kwargs(**extra):
    """Keyword arguments of a fast env on the divided box room (5 x 4 m)."""
    kw = {"scene": box_room(size=(5.0, 4.0), divider=True), "camera": dict(SMALL_CAMERA)}
    kw.update(extra)
    return kw
