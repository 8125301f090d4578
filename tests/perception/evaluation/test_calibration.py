"""The embodied calibration sweep against the embodied protocol it varies."""

from __future__ import annotations

import numpy as np
import pytest

from perception.data.datasets import SequenceDataset
from perception.evaluation.calibration import CalibrationResult, CalibrationSetting, calibrate_embodied
from perception.evaluation.methods import ModelMethod, load_model
from perception.evaluation.protocols import evaluate_embodied


@pytest.fixture(scope="module")
def swept(eval_data, tiny_checkpoints):
    data = SequenceDataset(eval_data)
    model = load_model(tiny_checkpoints["gpocc_pp"])
    result = calibrate_embodied(model, data, [0], [None, 0.3, 0.9], [None, 0.1], [None, 0.1], progress=False)
    return data, model, result


@pytest.mark.parametrize(
    "setting",
    [CalibrationSetting(None, None), CalibrationSetting(0.3, 0.1), CalibrationSetting(0.3, None, 0.1)],
)
def test_each_setting_scores_what_the_embodied_protocol_scores(swept, setting):
    data, model, result = swept
    method = ModelMethod("m", model, mapper_config=setting.mapper_config())
    expected = evaluate_embodied([method], data, progress=False)["m"].metrics
    np.testing.assert_array_equal(result.metrics[setting].confusion, expected.confusion)
    assert expected.confusion.sum() > 0


def test_rows_cover_every_setting_and_thresholds_change_the_score(swept):
    _, _, result = swept
    rows = result.rows()
    assert len(rows) == 12 and result.sequences == [0]
    by = {(r["occupancy_threshold"], r["carving_margin"], r["merge_radius"]): r for r in rows}
    assert (
        by[(0.9, None, None)]["recall"] < by[(0.3, None, None)]["recall"]
    )  # a higher tau keeps fewer voxels
    assert result.best()["iou"] == max(r["iou"] for r in rows)


def test_the_merge_radius_changes_the_memory_it_scores(swept):
    _, _, result = swept
    confusion = {
        s.merge_radius: m.confusion
        for s, m in result.metrics.items()
        if s.occupancy_threshold is None and s.carving_margin is None
    }
    assert not np.array_equal(confusion[None], confusion[0.1])


def test_results_round_trip_and_merge(swept):
    _, _, result = swept
    again = CalibrationResult.from_dict(result.to_dict())
    assert again.rows() == result.rows()
    other = CalibrationResult.from_dict({**result.to_dict(), "sequences": [1]})
    again.merge(other)
    assert again.sequences == [0, 1]
    doubled = again.metrics[CalibrationSetting(None, None)].confusion
    np.testing.assert_array_equal(doubled, 2 * result.metrics[CalibrationSetting(None, None)].confusion)
    with pytest.raises(ValueError, match="scored twice"):
        again.merge(other)


def test_bad_settings_are_errors(swept):
    data, model, _ = swept
    with pytest.raises(ValueError, match="thresholds"):
        calibrate_embodied(model, data, [0], [1.0], [None], progress=False)
    with pytest.raises(ValueError, match="carving margins"):
        calibrate_embodied(model, data, [0], [None], [-0.1], progress=False)
    with pytest.raises(ValueError, match="merge radii"):
        calibrate_embodied(model, data, [0], [None], [None], [0.0], progress=False)


def test_files_from_before_the_radius_axis_still_load(swept):
    _, _, result = swept
    old = result.to_dict()
    old["settings"] = [
        {k: v for k, v in row.items() if k != "merge_radius"}
        for row in old["settings"]
        if row["merge_radius"] is None
    ]
    loaded = CalibrationResult.from_dict(old)
    assert set(loaded.metrics) == {s for s in result.metrics if s.merge_radius is None}


def test_the_per_ray_budget_is_an_axis_scored_as_the_protocol_scores_it(eval_data, tiny_checkpoints):
    data = SequenceDataset(eval_data)
    model = load_model(tiny_checkpoints["gpocc_pp"], prune_tau=0.0)  # the budget needs every anchor
    assert model.config.num_anchors == 2
    result = calibrate_embodied(model, data, [0], [0.5], [None], anchors_per_ray=[None, 1], progress=False)
    budget = CalibrationSetting(0.5, None, None, 1)
    method = ModelMethod("m", model, mapper_config=budget.mapper_config())
    expected = evaluate_embodied([method], data, progress=False)["m"].metrics
    np.testing.assert_array_equal(result.metrics[budget].confusion, expected.confusion)
    full = result.metrics[CalibrationSetting(0.5, None)].confusion
    assert not np.array_equal(full, expected.confusion) and "1 anchors per ray" in budget.label()
    again = CalibrationResult.from_dict(result.to_dict())
    assert again.rows() == result.rows()
