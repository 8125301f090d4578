"""The paired table: each agent minus a reference, episode by episode."""

from __future__ import annotations

import pytest

from agents.evaluation.report import markdown_report, paired_rows
from agents.evaluation.runner import EpisodeRecord, EvalResults, PolicyEvalConfig


def _record(agent: str, episode: int, iou: float, ratio: float, collisions: int) -> EpisodeRecord:
    return EpisodeRecord(
        agent=agent,
        episode=episode,
        scene=f"proc-val-{episode:05d}",
        seed=episode,
        area_m2=[0.0, 1.0],
        ratio=[0.0, ratio],
        collisions=collisions,
        metric_steps=[1],
        iou=[iou],
        miou=[iou / 2],
        scene_iou=[iou / 4],
        seconds=1.0,
    )


def _results() -> EvalResults:
    records = [_record("a", 0, 0.5, 0.6, 10), _record("a", 1, 0.6, 0.8, 20)]
    records += [_record("b", 0, 0.6, 0.5, 30), _record("b", 1, 0.9, 0.7, 20)]
    return EvalResults(config=PolicyEvalConfig(episodes=2, steps=1), agents=["a", "b"], records=records)


def test_paired_rows_are_the_per_episode_differences_against_the_reference():
    (row,) = paired_rows(_results(), "a")
    assert row["agent"] == "b" and row["episodes"] == "2"
    assert row["Δ IoU"] == "0.200 ± 0.100"  # +0.1 and +0.3
    assert row["Δ mIoU"] == "0.100 ± 0.050"
    assert row["Δ ratio"] == "-0.100 ± 0.000"
    assert row["Δ collisions"] == "10.000 ± 10.000"  # +20 and 0
    assert row["IoU higher in"] == "2 / 2"
    report = markdown_report(_results(), paired_against="a")
    assert "### Against a, episode by episode" in report and "| b | 2 | -0.100 ± 0.000 |" in report


def test_paired_rows_refuse_an_unknown_reference_or_other_episodes():
    with pytest.raises(ValueError, match=r"'c' is not an agent of this evaluation: \['a', 'b'\]"):
        paired_rows(_results(), "c")
    other = _results()
    other.records[-1].episode = 5
    with pytest.raises(ValueError, match="did not run the same episodes"):
        paired_rows(other, "a")
