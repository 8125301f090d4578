from __future__ import annotations

import pytest

from perception.models.config import PRESETS, GPOccConfig, preset
from perception.splatting import SplatConfig


def test_presets_set_the_documented_switches():
    assert (preset("gpocc").fusion, preset("gpocc").offsets, preset("gpocc").num_anchors) == (
        "none",
        False,
        16,
    )
    assert (preset("gpocc_fusion").fusion, preset("gpocc_fusion").offsets) == ("temporal", False)
    assert (preset("gpocc_pp").fusion, preset("gpocc_pp").offsets) == ("temporal", True)
    assert preset("gpocc_no_ray_sampling").num_anchors == 1
    assert preset("gpocc").prune_tau == 0.01
    assert set(PRESETS) == {"gpocc", "gpocc_fusion", "gpocc_pp", "gpocc_no_ray_sampling"}


def test_preset_overrides_and_unknown_name():
    assert preset("gpocc_pp", feature_dim=32, fusion_heads=2).feature_dim == 32
    with pytest.raises(ValueError, match="unknown name"):
        preset("gpocc_plus")
    with pytest.raises(ValueError, match="unknown fields"):
        preset("gpocc", anchors=3)


def test_a_preset_takes_a_nested_config_as_a_mapping():
    # what a JSON --model-overrides gives: {"splat": {"opacity_geometry": true}}
    cfg = preset("gpocc_pp", splat={"opacity_geometry": True})
    assert cfg.splat == SplatConfig(opacity_geometry=True) and cfg.fusion == "temporal"
    with pytest.raises(ValueError, match="'opacity_geom' -> 'opacity_geometry'"):
        preset("gpocc_pp", splat={"opacity_geom": True})


def test_dict_round_trip_and_unknown_keys():
    cfg = preset("gpocc_pp", splat=SplatConfig(radius_sigmas=4.0), backbone_widths=(8, 16, 16, 32))
    d = cfg.to_dict()
    assert isinstance(d["splat"], dict) and isinstance(d["backbone_widths"], list)
    assert GPOccConfig.from_dict(d) == cfg
    with pytest.raises(ValueError, match="unknown keys"):
        GPOccConfig.from_dict({**d, "dropout": 0.1})
    with pytest.raises(ValueError, match="unknown keys"):
        GPOccConfig.from_dict({**d, "splat": {**d["splat"], "sigma": 1}})


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"prior": "vggt"}, "prior"),
        ({"fusion": "spatial"}, "fusion"),
        ({"num_anchors": 0}, "num_anchors"),
        ({"d_max": 0.0}, "d_max"),
        ({"prune_tau": 1.5}, "prune_tau"),
        ({"feature_dim": 30, "fusion_heads": 4}, "divisible"),
        ({"prior": "depth_anything"}, "depth_anything_path"),
        ({"fusion_pool": 3}, "fusion_pool"),
        ({"cache_window": 0}, "cache_window"),
    ],
)
def test_bad_values_are_rejected_with_the_field_named(changes, match):
    with pytest.raises(ValueError, match=match):
        GPOccConfig(**changes)
