"""Policy files: a pickled SB3 zip is refused unless trusted; a weights-only policy loads, names its faults."""

from __future__ import annotations

import base64
import json
import pickle
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.evaluation.cli import main as eval_main
from agents.sb3.algorithms import algorithm_class
from agents.sb3.config import PolicyTrainConfig
from agents.sb3.evaluate import main as evaluate_main
from agents.sb3.export import export_policy
from agents.sb3.policy_agent import PolicyAgent
from agents.sb3.policy_io import (
    PolicyFileError,
    load_policy,
    load_policy_into,
    save_policy,
    space_from_json,
    space_to_json,
)
from agents.sb3.train import policy_kwargs
from agents.sb3.train_cli import main as train_main


class _CreatesFile:
    """Unpickling this creates ``path``: a stand-in for any code a zip's pickles could run."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def _evil_zip(tmp_path):
    marker = tmp_path / "pwned.txt"
    blob = base64.b64encode(pickle.dumps(_CreatesFile(str(marker)))).decode()
    data = {"policy_class": {":type:": "<class 'x'>", ":serialized:": blob}}
    path = tmp_path / "evil.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps(data))
    return path, marker


def test_a_pickled_zip_is_refused_without_trust_pickle_and_runs_nothing(tmp_path, capsys):
    path, marker = _evil_zip(tmp_path)
    out = str(tmp_path / "out")
    assert evaluate_main([str(path), "--episodes", "1", "--steps", "1", "--output-dir", out]) == 2
    assert eval_main(["--agents", f"ppo:{path}", "--episodes", "1", "--steps", "1", "--output-dir", out]) == 2
    assert train_main(["--resume", str(path), "--output-dir", out, "--total-timesteps", "8"]) == 2
    err = capsys.readouterr().err
    assert err.count("can run code when loaded: refused") == 3 and "--trust-pickle" in err
    assert "Traceback" not in err
    with pytest.raises(PolicyFileError, match="refused"):
        PolicyAgent.load(path)
    with pytest.raises(PolicyFileError, match="refused"):
        PolicyTrainConfig(resume=str(path))
    assert not marker.exists() and not (tmp_path / "out").exists()
    # The file really is dangerous: trusted, SB3 unpickles it and the file appears.
    with pytest.raises(Exception):  # noqa: B017  (what fails after the pickle ran does not matter)
        PolicyAgent.load(path, trust_pickle=True)
    assert marker.exists()


def _space() -> gym.spaces.Dict:
    return gym.spaces.Dict(
        {
            "rgb": gym.spaces.Box(0, 255, (3, 32, 32), np.uint8),
            "pose": gym.spaces.Box(
                np.array([-1000, -1000, -np.pi, -np.pi / 2], np.float32),
                np.array([1000, 1000, np.pi, np.pi / 2], np.float32),
                (4,),
                np.float32,
            ),
            "coverage": gym.spaces.Box(0.0, 1.0, (1,), np.float32),
        }
    )


class _SpacesEnv(gym.Env):
    def __init__(self) -> None:
        self.observation_space = _space()
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def test_weights_only_policy_round_trip_and_faults(tmp_path):
    assert space_from_json(json.loads(json.dumps(space_to_json(_space())))) == _space()
    config = PolicyTrainConfig()
    algo = algorithm_class("PPO")
    model = algo(
        "MultiInputPolicy", _SpacesEnv(), policy_kwargs=policy_kwargs(config), n_steps=8, batch_size=8, seed=0
    )
    model.num_timesteps = 40
    path = save_policy(model, tmp_path / "policy.pt")
    policy, saved = load_policy(path)
    assert saved["algo"] == "PPO" and saved["num_timesteps"] == 40
    obs = _space().sample()
    np.testing.assert_array_equal(
        policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    fresh = algo(
        "MultiInputPolicy", _SpacesEnv(), policy_kwargs=policy_kwargs(config), n_steps=8, batch_size=8, seed=1
    )
    load_policy_into(fresh, path)
    assert fresh.num_timesteps == 40
    for a, b in zip(fresh.policy.parameters(), model.policy.parameters(), strict=True):
        torch.testing.assert_close(a, b)

    (tmp_path / "empty.pt").write_bytes(b"")
    (tmp_path / "empty.json").write_text((tmp_path / "policy.json").read_text())
    with pytest.raises(PolicyFileError, match=r"empty\.pt is empty"):
        load_policy(tmp_path / "empty.pt")
    torch.save(
        {"format": "gpocc-env/sb3-policy", "state_dict": {}, "x": _CreatesFile(str(tmp_path / "p"))},
        tmp_path / "bad.pt",
    )
    (tmp_path / "bad.json").write_text((tmp_path / "policy.json").read_text())
    with pytest.raises(PolicyFileError, match=r"bad\.pt is not a gpocc-env policy file.*not loaded") as err:
        load_policy(tmp_path / "bad.pt")
    assert "weights_only=False" not in str(err.value) and not (tmp_path / "p").exists()
    (tmp_path / "lone.pt").write_bytes(path.read_bytes())
    with pytest.raises(FileNotFoundError, match=r"lone\.json does not exist"):
        load_policy(tmp_path / "lone.pt")


def test_an_exported_policy_acts_the_same_without_its_optimizer(tmp_path):
    config = PolicyTrainConfig()
    model = algorithm_class("PPO")(
        "MultiInputPolicy", _SpacesEnv(), policy_kwargs=policy_kwargs(config), n_steps=8, batch_size=8, seed=0
    )
    run = tmp_path / "run"
    path = save_policy(model, run / "checkpoints" / "model_8_steps.pt")
    with pytest.raises(FileNotFoundError, match=r"no train_config\.json"):
        export_policy(path, tmp_path / "shipped")
    config.save_json(run / "train_config.json")
    shipped = export_policy(path, tmp_path / "shipped")
    assert torch.load(shipped, weights_only=True)["optimizer"] is None
    assert shipped.stat().st_size < path.stat().st_size
    assert PolicyTrainConfig.load_json(shipped.parent / "train_config.json").env == config.env
    obs = _space().sample()
    policy, _ = load_policy(shipped)
    np.testing.assert_array_equal(
        policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    with pytest.raises(ValueError, match="mapper='oracle'; mapper_checkpoint applies to a learned-mapper"):
        export_policy(path, tmp_path / "retargeted", mapper_checkpoint="assets/checkpoints/gpocc_pp.pt")


def test_an_exported_policy_can_name_another_mapper_checkpoint(tmp_path):
    """The next round of active data: the same weights, the env reading a fine-tuned model."""
    from assets import asset_path

    shipped = asset_path("policies", "ppo_gpocc", "policy.pt")
    model = tmp_path / "fine_tuned.pt"
    model.write_bytes(b"a checkpoint")  # export only names it; the env reads it
    out = export_policy(shipped, tmp_path / "next", mapper_checkpoint=str(model))
    before = PolicyTrainConfig.load_json(shipped.parent / "train_config.json")
    after = PolicyTrainConfig.load_json(out.parent / "train_config.json")
    assert after.env == before.env.replace(mapper_checkpoint=str(model))
    a, b = (
        torch.load(out, weights_only=True)["state_dict"],
        torch.load(shipped, weights_only=True)["state_dict"],
    )
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # the same weights
    with pytest.raises(FileNotFoundError, match="no mapper checkpoint at"):
        export_policy(shipped, tmp_path / "none", mapper_checkpoint=str(tmp_path / "missing.pt"))
    assert not (tmp_path / "none").exists()  # nothing written before the checks


def test_the_shipped_policy_runs_from_the_evaluation_cli(tmp_path):
    """assets/policies/ppo_gpocc: weights-only files and its env; a short episode (oracle mapper, same
    observation space as the learned one's) through the evaluation CLI."""
    from assets import asset_path

    shipped = asset_path("policies", "ppo_gpocc", "policy.pt")
    run = PolicyTrainConfig.load_json(shipped.parent / "train_config.json")
    assert run.env.mapper == "gpocc" and run.env.reward == "both" and run.env.image_size == 64
    assert torch.load(shipped, weights_only=True)["optimizer"] is None
    out = tmp_path / "eval"
    argv = ["--agents", f"ppo:{shipped}", "--scenes", "1", "--first-scene", "100", "--episodes", "1"]
    assert eval_main([*argv, "--steps", "6", "--image-size", "64", "--output-dir", str(out)]) == 0
    assert "| ppo |" in (out / "report.md").read_text()
