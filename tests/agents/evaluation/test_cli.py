"""The evaluation CLI runs one short episode per agent and writes its table and plot."""

from __future__ import annotations

import json

import pytest

from agents.evaluation.cli import main
from agents.evaluation.runner import PolicyEvalConfig, resolve_agents


def test_cli_writes_table_plot_and_json(tmp_path, capsys):
    out = tmp_path / "eval"
    argv = ["--agents", "random", "frontier", "--scenes", "1", "--first-scene", "1", "--episodes", "1"]
    argv += ["--steps", "8", "--metric-every", "4", "--image-size", "32", "--output-dir", str(out)]
    assert main(argv) == 0
    report = (out / "report.md").read_text()
    assert "| random |" in report and "| frontier |" in report and "### frontier" in report
    assert (out / "coverage.png").stat().st_size > 10_000
    data = json.loads((out / "results.json").read_text())
    recs = data["records"]
    assert [r["agent"] for r in recs] == ["random", "frontier"]
    assert all(len(r["area_m2"]) == 9 and r["metric_steps"] == [4, 8] for r in recs)
    assert recs[0]["scene"] == recs[1]["scene"]  # same scene and start for every agent
    assert "| random |" in capsys.readouterr().out


def test_eval_config_and_agent_names_are_checked(tmp_path):
    with pytest.raises(ValueError, match="unknown scripted agent"):
        resolve_agents(["nope"])
    with pytest.raises(FileNotFoundError, match="GPOcc"):
        PolicyEvalConfig(mapper="gpocc", mapper_checkpoint=str(tmp_path / "none.pt"))
    with pytest.raises(ValueError, match="steps"):
        PolicyEvalConfig(steps=0)
