from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
import torch

from perception.checkpoints import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from perception.models import GPOccModel, preset

SMALL = {"feature_dim": 16, "backbone_widths": (8, 16, 16, 16), "head_hidden": 16, "fusion_heads": 2}


def _inputs():
    gen = torch.Generator().manual_seed(0)
    K = torch.tensor([[16.0, 0, 16], [0, 16.0, 16], [0, 0, 1]]).expand(1, 2, 3, 3)
    return torch.rand(1, 2, 3, 32, 32, generator=gen), K, torch.eye(4).expand(1, 2, 4, 4)


def test_round_trip_restores_config_weights_and_outputs(tmp_path):
    torch.manual_seed(0)
    model = GPOccModel(preset("gpocc_pp", cache_window=4, **SMALL)).eval()
    path = save_checkpoint(tmp_path / "sub" / "model.pt", model, extra={"step": 12, "miou": 0.25})
    loaded = load_checkpoint(path)
    assert loaded.config == model.config and loaded.extra == {"step": 12, "miou": 0.25}
    assert not loaded.model.training
    with torch.no_grad():
        a, b = model(*_inputs()), loaded.model(*_inputs())
    torch.testing.assert_close(a.gaussians_world[0][1].means, b.gaussians_world[0][1].means, rtol=0, atol=0)
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["model.pt"]  # no temporary file left


def test_mapper_defaults_round_trip_and_are_checked(tmp_path):
    model = GPOccModel(preset("gpocc", **SMALL))
    plain = load_checkpoint(save_checkpoint(tmp_path / "plain.pt", model))
    assert plain.mapper_defaults == {}  # files without calibrated settings
    path = save_checkpoint(tmp_path / "m.pt", model, mapper_defaults={"occupancy_threshold": 0.999})
    assert load_checkpoint(path).mapper_defaults == {"occupancy_threshold": 0.999}
    with pytest.raises(ValueError, match=r"mapper_defaults.*occupancy_treshold"):
        save_checkpoint(tmp_path / "bad.pt", model, mapper_defaults={"occupancy_treshold": 0.9})
    with pytest.raises(ValueError, match=r"mapper_defaults.*occupancy_threshold"):
        save_checkpoint(tmp_path / "bad.pt", model, mapper_defaults={"occupancy_threshold": 1.5})
    assert not (tmp_path / "bad.pt").exists()
    damaged = _resave(path, tmp_path, mapper_defaults={"occupancy_threshold": -1})
    with pytest.raises(CheckpointError, match=r"changed\.pt: its mapper_defaults"):
        load_checkpoint(damaged)


def test_a_foreign_pickle_is_refused_without_running_it(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "obj": Evil()}, path)
    with pytest.raises(CheckpointError, match=r"evil\.pt is not a GPOcc checkpoint.*not one to trust") as err:
        read_checkpoint(path)
    assert "weights_only=False" not in str(err.value)  # torch's advice to load it unsafely is not relayed
    (tmp_path / "text.pt").write_text("not a checkpoint")
    with pytest.raises(CheckpointError, match="not a GPOcc checkpoint"):
        load_checkpoint(tmp_path / "text.pt")
    torch.save({"state_dict": {}}, tmp_path / "plain.pt")
    with pytest.raises(CheckpointError, match="no 'format'"):
        load_checkpoint(tmp_path / "plain.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


def _resave(path, tmp_path, **changes):
    payload = read_checkpoint(path)
    payload.update(changes)
    out = tmp_path / "changed.pt"
    torch.save(payload, out)
    return out


def test_incompatible_versions_configs_and_weights_are_clear_errors(tmp_path):
    model = GPOccModel(preset("gpocc", **SMALL))
    path = save_checkpoint(tmp_path / "m.pt", model)
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(_resave(path, tmp_path, format_version=99))
    cfg = {**read_checkpoint(path)["config"], "new_switch": True}
    with pytest.raises(CheckpointError, match="new_switch"):
        load_checkpoint(_resave(path, tmp_path, config=cfg))
    state = dict(read_checkpoint(path)["state_dict"])
    state.pop(next(iter(state)))
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(_resave(path, tmp_path, state_dict=state))
    payload = read_checkpoint(path)
    del payload["config"]
    torch.save(payload, tmp_path / "noconfig.pt")
    with pytest.raises(CheckpointError, match="required keys"):
        load_checkpoint(tmp_path / "noconfig.pt")
    with pytest.raises(ValueError, match="differs"):
        save_checkpoint(tmp_path / "x.pt", model, preset("gpocc_pp"))


# file: (fusion, offsets, anchors per ray, prior, opacity pruning, embodied threshold, the mapper's
# per-ray budget, depth-geometry features), as README and perception.md say; pruning off (but for
# gpocc_pp_rgbd.pt, twentieth session: the paper's tau, pruned inside the per-ray merge) and each
# rule calibrated on train (perception.md: eighth session; the per-ray budget of gpocc_pp.pt, ninth
# session; the geometry features of gpocc_pp_rgbd.pt, fourteenth session)
SHIPPED = {
    "gpocc_pp.pt": ("temporal", True, 16, "builtin", 0.0, 0.9, 2, False),
    "gpocc.pt": ("none", False, 16, "builtin", 0.0, 0.9995, None, False),
    "gpocc_fusion.pt": ("temporal", False, 16, "builtin", 0.0, 0.9995, None, False),
    "gpocc_no_ray_sampling.pt": ("none", False, 1, "builtin", 0.0, 0.9, None, False),
    "gpocc_pp_rgbd.pt": ("temporal", True, 16, "sensor_depth", 0.01, 0.65, 4, True),
}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_checkpoints_load_and_are_the_models_they_are_named_for(name):
    path = Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / name
    assert path.stat().st_size <= 20 * 2**20  # the limit per checkpoint
    loaded = load_checkpoint(path)
    c, tau = loaded.config, loaded.mapper_defaults["occupancy_threshold"]
    budget = loaded.mapper_defaults.get("anchors_per_ray")
    got = (c.fusion, c.offsets, c.num_anchors, c.prior, c.prune_tau, tau, budget, c.geometry_features)
    assert got == SHIPPED[name]
    assert "calibration" in loaded.extra  # where the threshold came from


def test_empty_truncated_and_nan_checkpoints_are_named(tmp_path):
    (tmp_path / "empty.pt").write_bytes(b"")
    with pytest.raises(
        CheckpointError, match=r"empty\.pt is empty \(0 bytes\): a truncated or unfinished write"
    ):
        load_checkpoint(tmp_path / "empty.pt")
    model = GPOccModel(preset("gpocc", **SMALL))
    data = save_checkpoint(tmp_path / "good.pt", model).read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"cut\.pt is truncated or damaged"):
        load_checkpoint(tmp_path / "cut.pt")
    name = next(n for n, p in model.named_parameters() if p.numel() > 1)
    with torch.no_grad():
        dict(model.named_parameters())[name].view(-1)[0] = float("nan")
    save_checkpoint(tmp_path / "nan.pt", model)
    with pytest.raises(
        CheckpointError, match=rf"nan\.pt: weight {re.escape(repr(name))} holds 1 non-finite value"
    ):
        load_checkpoint(tmp_path / "nan.pt")


def test_concurrent_saves_use_their_own_temporary_files(tmp_path, monkeypatch):
    seen = []
    real_save = torch.save

    def spy(obj, f, *args, **kwargs):
        seen.append(Path(f).name)
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", spy)
    model = GPOccModel(preset("gpocc", **SMALL))
    save_checkpoint(tmp_path / "model.pt", model)
    save_checkpoint(tmp_path / "model.pt", model)
    assert len(set(seen)) == 2 and all(n != "model.pt.tmp" and str(os.getpid()) in n for n in seen)
    assert load_checkpoint(tmp_path / "model.pt").config == model.config
