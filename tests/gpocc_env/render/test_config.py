"""RenderConfig validation and the camera model it implies."""

from __future__ import annotations

import pytest

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.render import RenderConfig


def test_default_camera_is_128_square_hfov_90():
    intr = RenderConfig().camera_intrinsics()
    assert (intr.width, intr.height) == (128, 128)
    assert intr.fx == pytest.approx(64.0) and intr.cx == pytest.approx(64.0)


def test_given_intrinsics_override_hfov_and_size():
    intr = CameraIntrinsics(fx=50.0, fy=55.0, cx=30.0, cy=20.0, width=64, height=48)
    assert RenderConfig(width=7, hfov_deg=10.0, intrinsics=intr).camera_intrinsics() == intr


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width": 0}, "width"),
        ({"hfov_deg": 180.0}, "hfov_deg"),
        ({"znear": 0.0}, "znear"),
        ({"znear": 5.0, "zfar": 1.0}, "znear"),
        ({"platform": "glx"}, "platform"),
        ({"ambient": 1.5}, "ambient"),
        ({"lighting": "pbr"}, "lighting"),
        ({"light_intensity": -1.0}, "light_intensity"),
        ({"backend": "vulkan"}, "backend"),
    ],
)
def test_bad_values_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RenderConfig(**kwargs)


def test_from_dict_rejects_unknown_keys_and_builds_intrinsics():
    with pytest.raises(ValueError, match="unknown keys"):
        RenderConfig.from_dict({"widht": 64})
    cfg = RenderConfig.from_dict(
        {"intrinsics": {"fx": 10.0, "fy": 10.0, "cx": 8.0, "cy": 8.0, "width": 16, "height": 16}, "zfar": 9.0}
    )
    assert cfg.camera_intrinsics().width == 16 and cfg.zfar == 9.0
