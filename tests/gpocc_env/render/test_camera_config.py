"""The one camera config: the env's rig is a RenderConfig the renderer takes as it is."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.envs.explore import ExploreEnv
from gpocc_env.render.config import ENV_ZFAR_M, RENDER_ZFAR_M, CameraConfig, RenderConfig
from tests.gpocc_env.envs.conftest import small_kwargs


def test_the_rig_is_a_render_config_with_the_env_far_plane():
    rig = CameraConfig.from_dict({"width": 64, "height": 48, "ambient": 0.6, "num_cameras": 2})
    assert isinstance(rig, RenderConfig) and rig.ambient == 0.6 and rig.yaw_offsets_deg is None
    assert (rig.zfar, RenderConfig().zfar) == (ENV_ZFAR_M, RENDER_ZFAR_M) == (10.0, 20.0)


def test_camera_checks_name_the_class_and_intrinsics_set_the_size():
    with pytest.raises(ValueError, match=r"CameraConfig\.width must be a positive int"):
        CameraConfig(width=0)
    with pytest.raises(ValueError, match=r"RenderConfig\.height=5000 exceeds the limit"):
        RenderConfig(height=5000)
    with pytest.raises(ValueError, match=r"CameraConfig\.yaw_offsets_deg has 1 values for num_cameras=2"):
        CameraConfig(num_cameras=2, yaw_offsets_deg=(0.0,))
    intr = {"fx": 40.0, "fy": 40.0, "cx": 40.0, "cy": 30.0, "width": 80, "height": 60}
    rig = CameraConfig.from_dict({"intrinsics": intr})
    assert rig.intrinsics == CameraIntrinsics(**intr) and (rig.width, rig.height) == (80, 60)


def test_render_fields_of_the_rig_reach_the_renderer():
    images = []
    for ambient in (0.1, 0.9):
        kw = small_kwargs()
        kw["camera"] = {**kw["camera"], "ambient": ambient}
        env = ExploreEnv(**kw)
        try:
            obs, _ = env.reset(seed=0)
            assert env.episode.world.renderer.config is env.config.camera  # handed over as it is
            images.append(obs["rgb"].astype(np.float64))
        finally:
            env.close()
    assert images[1].mean() > images[0].mean() + 20  # more ambient light, a brighter frame
