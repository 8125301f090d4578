"""Dynamic geometry of the direct pass: moving triangles drawn with the scene, labelled, replaced per call."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.core.camera import look_at_pose
from gpocc_env.render.config import RenderConfig
from gpocc_env.render.renderer import SceneRenderer
from gpocc_env.scenes.streets.actors import Traffic
from tests.gpocc_env.agent.fake_scenes import box_room


@pytest.fixture(scope="module")
def renderer():
    r = SceneRenderer(box_room(size=(8.0, 8.0)), RenderConfig(width=48, height=48))
    if r.backend != "direct":
        pytest.skip("direct backend unavailable")
    yield r
    r.close()


def _car_soup(x: float) -> tuple[np.ndarray, ...]:
    traffic = Traffic([])
    soup = traffic._local_soup("car")
    pos = soup[0] + np.array([x, 4.0, 0.0])
    return pos, soup[1], soup[2], np.full(len(pos), 9, np.uint8)  # any class id: the label image carries it


def test_dynamic_box_is_drawn_with_depth_and_label(renderer):
    pose = look_at_pose(np.array([1.0, 4.0, 0.7]), np.array([4.0, 4.0, 0.7]))
    before = renderer.render(pose, modes=("rgb", "depth", "labels"))
    renderer.set_dynamic_geometry(*_car_soup(4.0))
    with_car = renderer.render(pose, modes=("rgb", "depth", "labels"))
    centre = (24, 24)
    assert with_car.labels[centre] == 9 and before.labels[centre] != 9
    # the car's rear face is 2.25 m behind its centre (x = 4), 0.75 m in front of the camera at x = 1
    assert with_car.depth[centre] == pytest.approx(0.75, abs=0.05)
    assert with_car.depth[centre] < before.depth[centre]
    renderer.set_dynamic_geometry(*_car_soup(6.0))  # moved 2 m away: replaced, not added
    moved = renderer.render(pose, modes=("depth",))
    assert moved.depth[centre] == pytest.approx(2.75, abs=0.05)
    empty = np.zeros((0, 3))
    renderer.set_dynamic_geometry(empty, empty, np.zeros((0, 4), np.uint8), np.zeros(0, np.uint8))
    cleared = renderer.render(pose, modes=("depth", "labels"))
    assert np.array_equal(cleared.labels, before.labels)


def test_dynamic_geometry_survives_a_new_context(renderer):
    renderer.set_dynamic_geometry(*_car_soup(4.0))
    renderer.close()  # the next render creates a new direct pass, which must get the geometry again
    pose = look_at_pose(np.array([1.0, 4.0, 0.7]), np.array([4.0, 4.0, 0.7]))
    assert renderer.render(pose, modes=("labels",)).labels[24, 24] == 9


def test_bad_dynamic_geometry_is_refused(renderer):
    with pytest.raises(ValueError, match="3T"):
        renderer.set_dynamic_geometry(
            np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 4), np.uint8), np.zeros(4)
        )
