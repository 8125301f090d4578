"""The README's demo CLI runs an episode and writes its pictures."""

from __future__ import annotations

import json

from gpocc_env.cli.demo import main, parse_args


def test_demo_defaults_to_the_shipped_gpocc_checkpoint():
    args = parse_args([])
    assert args.mapper == "gpocc" and args.steps == 150 and args.gif_every == 1 and args.metrics_every == 1
    assert parse_args(["--mapper", "oracle"]).steps == 250


def test_demo_with_the_learned_mapper(tmp_path, capsys):
    assert main(["--steps", "3", "--gif-every", "0", "--metrics-every", "3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "mapper gpocc: IoU" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 3 and 0.0 <= summary["iou"] <= 1.0 and 0.0 <= summary["miou"] <= 1.0


def test_demo_writes_outputs(tmp_path, capsys):
    assert (
        main(
            [
                "--mapper",
                "oracle",
                "--steps",
                "6",
                "--size",
                "64",
                "--gif-every",
                "2",
                "--metrics-every",
                "3",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "explored" in out and "IoU" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 6 and 0.0 < summary["explored_ratio"] <= 1.0 and summary["iou"] > 0.5
    assert (tmp_path / "episode.gif").stat().st_size > 0 and (tmp_path / "coverage.png").stat().st_size > 0


def test_walker_turns_towards_open_space():
    import numpy as np

    from gpocc_env.agent.walker import ForwardUntilBlocked, WalkerConfig

    walker = ForwardUntilBlocked(WalkerConfig.demo(wander_every=1000), np.random.default_rng(0))
    depth = np.ones((8, 8, 1), dtype=np.float32)
    depth[:, 4:] = 5.0  # open space on the right
    assert walker.act(False, depth) == 0
    assert walker.act(True, depth) == 2  # blocked: turn right


def test_drive_demo_writes_the_six_camera_gif_and_the_bev_map(tmp_path, capsys):
    assert parse_args(["--drive"]).mapper == "oracle" and parse_args(["--drive"]).steps == 120
    assert main(["--drive", "--steps", "3", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "mapper oracle: IoU" in out
    summary = json.loads((tmp_path / "drive_summary.json").read_text())
    assert summary["steps"] == 3 and summary["route_progress_m"] > 0 and 0.0 < summary["iou"] <= 100.0
    assert (tmp_path / "drive.gif").stat().st_size > 0 and (tmp_path / "bev.png").stat().st_size > 0
    assert main(["--drive", "--mapper", "lidar", "--out", str(tmp_path)]) == 2
    assert "--mapper must be one of" in capsys.readouterr().err
    # the learned mapper of the streets (the shipped assets/checkpoints/gpocc_pp_drive.pt)
    assert main(["--drive", "--mapper", "gpocc", "--steps", "2", "--out", str(tmp_path / "gpocc")]) == 0
    assert "mapper gpocc: IoU" in capsys.readouterr().out
