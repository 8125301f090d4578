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
    assert all(len(r["scene_iou"]) == 2 and 0.0 <= r["scene_iou"][-1] <= 1.0 for r in recs)
    assert "scene IoU" in report
    assert recs[0]["scene"] == recs[1]["scene"]  # same scene and start for every agent
    assert "| random |" in capsys.readouterr().out


def test_eval_config_and_agent_names_are_checked(tmp_path):
    with pytest.raises(ValueError, match="unknown scripted agent"):
        resolve_agents(["nope"])
    with pytest.raises(FileNotFoundError, match="GPOcc"):
        PolicyEvalConfig(mapper="gpocc", mapper_checkpoint=str(tmp_path / "none.pt"))
    with pytest.raises(ValueError, match="steps"):
        PolicyEvalConfig(steps=0)
    with pytest.raises(ValueError, match="torch_threads must be a positive int"):
        PolicyEvalConfig(torch_threads=0)


def test_a_paired_reference_that_is_not_an_agent_fails_before_any_episode(tmp_path, capsys):
    argv = ["--agents", "random", "--episodes", "1", "--steps", "2", "--output-dir", str(tmp_path / "x")]
    assert main([*argv, "--paired-against", "frontier"]) != 0
    assert "--paired-against 'frontier' is not one of the agents ['random']" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_torch_threads_hold_for_the_run_and_come_back(tmp_path, monkeypatch):
    import torch

    from agents.evaluation import runner

    seen: list[int] = []
    original = runner._run_episode

    def recording(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return original(*args, **kwargs)

    monkeypatch.setattr(runner, "_run_episode", recording)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        argv = [
            "--agents",
            "random",
            "--scenes",
            "1",
            "--first-scene",
            "1",
            "--episodes",
            "1",
            "--steps",
            "2",
        ]
        assert main([*argv, "--image-size", "32", "--torch-threads", "1", "--output-dir", str(tmp_path)]) == 0
        assert seen == [1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_evaluations_of_other_agents_merge_into_one_report(tmp_path, capsys):
    common = ["--scenes", "1", "--first-scene", "1", "--episodes", "1", "--steps", "6", "--image-size", "32"]
    for name in ("random", "forward_turn"):
        assert main(["--agents", name, *common, "--output-dir", str(tmp_path / name)]) == 0
    out = tmp_path / "both"
    assert (
        main(["--merge", str(tmp_path / "random"), str(tmp_path / "forward_turn"), "--output-dir", str(out)])
        == 0
    )
    data = json.loads((out / "results.json").read_text())
    assert data["agents"] == ["random", "forward_turn"] and len(data["records"]) == 2
    report = (out / "report.md").read_text()
    assert "| random |" in report and "| forward_turn |" in report and "steps/s" in report
    assert "Against" not in report
    merge = ["--merge", str(tmp_path / "random"), str(tmp_path / "forward_turn"), "--output-dir", str(out)]
    assert main([*merge, "--paired-against", "random"]) == 0
    assert "### Against random, episode by episode" in (out / "report.md").read_text()
    assert main([*merge[:-1], str(tmp_path / "unwritten"), "--paired-against", "frontier"]) != 0
    assert "'frontier' is not an agent of this evaluation" in capsys.readouterr().err
    assert not (tmp_path / "unwritten").exists()  # refused before any file or folder is written
    # the same agent twice: a one-line error, not a silent double
    assert (
        main(["--merge", str(tmp_path / "random"), str(tmp_path / "random"), "--output-dir", str(out)]) != 0
    )
    assert "agents ['random'] appear in two evaluations" in capsys.readouterr().err
    assert main(["--agents", "random", *common, "--steps", "5", "--output-dir", str(tmp_path / "short")]) == 0
    # other episodes: refused, naming the field
    assert main(["--merge", str(tmp_path / "random"), str(tmp_path / "short"), "--output-dir", str(out)]) != 0
    assert "differs from the first in ['steps']" in capsys.readouterr().err


def test_results_saved_before_the_scene_iou_still_merge_and_plot(tmp_path):
    """A results.json of an older run has no scene_iou samples: the plot leaves out that panel."""
    common = ["--scenes", "1", "--first-scene", "1", "--episodes", "1", "--steps", "4", "--image-size", "32"]
    old = tmp_path / "old"
    assert main(["--agents", "random", *common, "--metric-every", "2", "--output-dir", str(old)]) == 0
    data = json.loads((old / "results.json").read_text())
    assert all(len(r["scene_iou"]) == 2 for r in data["records"])
    for r in data["records"]:
        del r["scene_iou"]
    (old / "results.json").write_text(json.dumps(data))
    out = tmp_path / "merged"
    assert main(["--merge", str(old), "--output-dir", str(out)]) == 0
    assert (out / "coverage.png").stat().st_size > 10_000
    assert "| random |" in (out / "report.md").read_text()
