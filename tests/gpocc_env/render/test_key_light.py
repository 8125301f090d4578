"""The baked key light: the default shading is unchanged, a direction and a strength change it."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.render import RenderConfig
from gpocc_env.render.gl_scene import KEY_LIGHT_DIR, baked_colors


def _reference(colors, normals, ambient, direction, strength):
    shade = np.minimum(ambient + (1 - ambient) * strength * np.abs(normals @ direction), 1.0)
    out = colors.copy()
    out[:, :3] = np.clip(np.rint(colors[:, :3] * shade[:, None]), 0, 255).astype(np.uint8)
    return out


def test_baked_colors_match_the_reference_and_the_default_is_the_old_rule():
    rng = np.random.default_rng(0)
    colors = rng.integers(0, 256, size=(200, 4)).astype(np.uint8)
    normals = rng.normal(size=(200, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    old = colors.copy()
    shade = 0.35 + 0.65 * np.abs(normals @ KEY_LIGHT_DIR)
    old[:, :3] = np.clip(np.rint(colors[:, :3] * shade[:, None]), 0, 255).astype(np.uint8)
    assert np.array_equal(baked_colors(colors, normals, 0.35), old)
    d = np.array([0.0, 0.6, 0.8])
    for strength in (0.5, 1.0, 1.4):
        got = baked_colors(colors, normals, 0.2, tuple(d), strength)
        assert np.array_equal(got, _reference(colors, normals, 0.2, d, strength))
    assert not np.array_equal(
        baked_colors(colors, normals, 0.2, tuple(d), 0.5), baked_colors(colors, normals, 0.2)
    )


def test_render_config_normalises_the_light_and_checks_it():
    assert RenderConfig().key_light_dir is None
    assert RenderConfig(key_light_dir=(0, 0, 2)).key_light_dir == (0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="key_light_dir"):
        RenderConfig(key_light_dir=(0, 0, 0))
    with pytest.raises(ValueError, match="key_light_strength"):
        RenderConfig(key_light_strength=-1)
