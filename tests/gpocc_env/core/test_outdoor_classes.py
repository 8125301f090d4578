"""The outdoor class set sits beside the indoor one and scene parts check ids against their own set."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gpocc_env.core import classes
from gpocc_env.core.classes import OutdoorClassId
from gpocc_env.scenes.scene import ScenePart


def test_outdoor_set_is_surroundocc_order_and_indoor_unchanged():
    assert classes.OUTDOOR_CLASS_NAMES[:5] == ("empty", "barrier", "bicycle", "bus", "car")
    assert classes.OUTDOOR_CLASS_NAMES[11:] == (
        "driveable_surface",
        "other_flat",
        "sidewalk",
        "terrain",
        "manmade",
        "vegetation",
    )
    assert classes.num_classes("outdoor") == len(classes.OUTDOOR_CLASS_NAMES) == 17
    assert classes.OUTDOOR_CLASS_COLORS.shape == (17, 3)
    assert len({tuple(c) for c in classes.OUTDOOR_CLASS_COLORS}) == 17  # every class tells apart
    # the indoor set is untouched
    assert classes.NUM_CLASSES == classes.num_classes("indoor") == 12
    assert classes.class_names("indoor") == classes.CLASS_NAMES
    with pytest.raises(ValueError, match="unknown class set"):
        classes.num_classes("street")


def test_colorize_outdoor():
    labels = np.array([[0, 4], [16, 255]], dtype=np.uint8)
    rgb = classes.colorize_outdoor(labels)
    assert rgb.shape == (2, 2, 3)
    assert rgb[0, 1].tolist() == classes.OUTDOOR_CLASS_COLORS[4].tolist()
    assert rgb[1, 1].tolist() == [0, 0, 0]


def test_scene_part_checks_ids_against_its_class_set():
    mesh = trimesh.creation.box()
    part = ScenePart(mesh, int(OutdoorClassId.VEGETATION), 1, "solid", "tree", class_set="outdoor")
    assert part.class_name == "vegetation"
    with pytest.raises(ValueError, match=r"1\.\.11"):
        ScenePart(mesh, int(OutdoorClassId.VEGETATION), 1, "solid", "tree")
    with pytest.raises(ValueError, match=r"1\.\.16"):
        ScenePart(mesh, 17, 1, "solid", "x", class_set="outdoor")
