"""Every command line reports an error in one line with exit status 2; ``--debug`` shows the traceback."""

from __future__ import annotations

import pytest

from gpocc_env.core.cli import one_line


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_a_missing_data_folder_is_named_before_any_role_check(tmp_path, capsys):
    from perception.evaluation.cli import main

    argv = [
        "--data-dir",
        str(tmp_path / "nope"),
        "--out-dir",
        str(tmp_path / "o"),
        "--checkpoints",
        "gpocc=x.pt",
    ]
    assert main(argv) == 2  # --main defaults to gpocc_pp, not among the roles: the data folder comes first
    err = _one_error_line(capsys)
    assert "no data set folder" in err and "nope" in err and "role" not in err
    with pytest.raises(FileNotFoundError, match="no data set folder"):
        main([*argv, "--debug"])


def test_bad_json_flags_are_argument_errors_naming_the_flag(tmp_path, capsys):
    from agents.sb3.train_cli import main as sb3_train
    from perception.training.cli import main as train

    with pytest.raises(SystemExit) as exit_:
        train(["--data-dir", str(tmp_path), "--out-dir", str(tmp_path), "--model-overrides", "{bad"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--model-overrides" in err and "not valid JSON" in err
    with pytest.raises(SystemExit):
        train(["--data-dir", str(tmp_path), "--out-dir", str(tmp_path), "--loss", "[1]"])
    assert "--loss: expected a JSON object" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sb3_train(["--algo-kwargs", "{'n_steps': 8}"])
    assert "--algo-kwargs: not valid JSON" in capsys.readouterr().err


def test_library_errors_become_one_line(tmp_path, capsys):
    from gpocc_env.cli.tour import main as tour
    from perception.data.cli import main as build

    assert tour(["--scene", "no_such_scene", "--out", str(tmp_path)]) == 2
    assert "cannot make a scene of 'no_such_scene'" in _one_error_line(capsys)
    args = ["--split", "val", "--num-scenes", "0", "--out-dir", str(tmp_path / "d")]
    assert build(args) == 2
    assert "num_scenes" in _one_error_line(capsys)
    with pytest.raises(ValueError, match="num_scenes"):
        build([*args, "--debug"])


def test_one_line_keeps_the_type_and_the_first_line():
    assert one_line(ValueError("bad\nmore detail")) == "ValueError: bad"
    assert one_line(KeyError("key")) == "KeyError: key"
    assert one_line(RuntimeError()) == "RuntimeError"
