"""Training: the loss falls on a tiny set, exact resume, config checks, the CLI, 2-process DDP."""

from __future__ import annotations

import dataclasses
import os
import socket

import pytest
import torch
import torch.multiprocessing as mp

from perception.checkpoints import load_checkpoint, save_checkpoint
from perception.data import FrameDataset
from perception.losses import LossConfig
from perception.losses.opacity import opacity_sparsity
from perception.models import GPOccModel, preset
from perception.priors.rays import camera_rays
from perception.priors.sensor_depth import downsample_depth_to_range
from perception.splatting import SplatConfig
from perception.training import OccupancyTrainConfig, Trainer, TrainStateError, train
from perception.training.loop import _collate
from perception.training.steps import PriorStep, SemanticStep, TrainingStep, mirror_frames
from tests.perception.tiny_model import TINY_MODEL


def _config(data, out, **changes) -> OccupancyTrainConfig:
    base = dict(
        data_dir=str(data),
        out_dir=str(out),
        preset="gpocc_pp",
        model_overrides=TINY_MODEL,
        monocular_steps=3,
        temporal_steps=0,
        warmup_steps=1,
        lr=2e-3,
        progress=False,
        num_threads=1,
        checkpoint_every=1000,
    )
    base.update(changes)
    return OccupancyTrainConfig(**base)


def _mean_loss(model, data) -> float:
    step = TrainingStep(model, OccupancyTrainConfig(data_dir=".", out_dir=".").loss)
    ds = FrameDataset(data)
    with torch.no_grad():
        return float(
            sum(step(_collate([ds[i]], torch.device("cpu")), temporal=False)[0] for i in range(len(ds)))
        )


def test_a_few_steps_reduce_the_loss(tiny_train_data, tmp_path):
    trainer = Trainer(_config(tiny_train_data, tmp_path, monocular_steps=12, preset="gpocc"))
    before = _mean_loss(trainer.model, tiny_train_data)
    trainer.run()
    after = _mean_loss(trainer.model, tiny_train_data)
    assert after < 0.9 * before


def _prior_loss(model, data) -> float:
    step = PriorStep(model, OccupancyTrainConfig(data_dir=".", out_dir=".").loss)
    ds = FrameDataset(data)
    with torch.no_grad():
        return float(step(_collate([ds[i] for i in range(len(ds))], torch.device("cpu")))[0])


def test_prior_stage_trains_only_the_prior_and_lowers_the_depth_loss(tiny_train_data, tmp_path):
    trainer = Trainer(
        _config(
            tiny_train_data, tmp_path, prior_steps=15, prior_batch_size=4, monocular_steps=0, prior_lr=3e-3
        )
    )
    before_state = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    before = _prior_loss(trainer.model, tiny_train_data)
    trainer.run()
    assert _prior_loss(trainer.model, tiny_train_data) < 0.8 * before
    changed = {k for k, v in trainer.model.state_dict().items() if not torch.equal(v, before_state[k])}
    assert changed and all(k.startswith("prior.") for k in changed), sorted(changed)[:5]


def test_frozen_prior_stays_fixed_while_the_heads_learn(tiny_train_data, tmp_path):
    trainer = Trainer(
        _config(
            tiny_train_data, tmp_path, freeze_prior=True, monocular_steps=2, temporal_steps=1, clip_length=2
        )
    )
    before_state = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.run()
    changed = {k for k, v in trainer.model.state_dict().items() if not torch.equal(v, before_state[k])}
    assert not any(k.startswith("prior.") for k in changed), sorted(changed)[:5]
    assert any(k.startswith("gaussian_head.") for k in changed) and any(
        k.startswith("fusion.") for k in changed
    )
    # AdamW holds state for the trainable parameters only (weight decay must not shrink the prior either)
    n_trainable = sum(1 for n, _ in trainer.model.named_parameters() if not n.startswith("prior."))
    assert len(trainer.optimizer.state) == n_trainable


def test_prior_lr_scale_moves_the_prior_by_that_fraction_of_a_full_step(tiny_train_data, tmp_path):
    """AdamW's first step is lr * m / (sqrt(v) + eps) + decay, linear in lr: same gradients, scaled step."""
    deltas = {}
    for scale in (1.0, 0.25):
        trainer = Trainer(
            _config(tiny_train_data, tmp_path / str(scale), prior_lr_scale=scale, max_steps_this_run=1)
        )
        before = {k: v.detach().clone() for k, v in trainer.model.named_parameters()}
        trainer.run()
        deltas[scale] = {k: v.detach() - before[k] for k, v in trainer.model.named_parameters()}
        if scale != 1:
            heads, prior = trainer.optimizer.param_groups
            assert prior["lr"] == pytest.approx(0.25 * heads["lr"])
            names = {id(p): n for n, p in trainer.model.named_parameters()}
            assert {names[id(p)] for p in prior["params"]} == {
                n for n in names.values() if n.startswith("prior.")
            }
    moved_prior = [k for k, d in deltas[1.0].items() if k.startswith("prior.") and d.abs().max() > 0]
    moved_heads = [k for k, d in deltas[1.0].items() if not k.startswith("prior.") and d.abs().max() > 0]
    assert moved_prior and moved_heads
    for k in moved_prior:
        torch.testing.assert_close(deltas[0.25][k], 0.25 * deltas[1.0][k], rtol=1e-3, atol=1e-7, msg=k)
    for k in moved_heads:
        torch.testing.assert_close(deltas[0.25][k], deltas[1.0][k], rtol=1e-3, atol=1e-7, msg=k)


def test_prior_lr_scale_resumes_exactly(tiny_train_data, tmp_path):
    kw = dict(monocular_steps=3, prior_lr_scale=0.5)
    full = Trainer(_config(tiny_train_data, tmp_path / "full", **kw))
    full.run()
    Trainer(_config(tiny_train_data, tmp_path / "part", max_steps_this_run=1, **kw)).run()
    resumed = Trainer(_config(tiny_train_data, tmp_path / "part", **kw))
    assert resumed.lr_scales == [1.0, 0.5] and len(resumed.optimizer.param_groups) == 2
    resumed.run()
    for (k, a), b in zip(full.model.state_dict().items(), resumed.model.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6, msg=k)


def test_stages_run_in_order_prior_semantic_monocular_temporal(tiny_train_data, tmp_path):
    c = _config(
        tiny_train_data,
        tmp_path,
        prior_steps=2,
        semantic_steps=2,
        monocular_steps=3,
        temporal_steps=1,
        clip_length=2,
    )
    assert [c.stage_of(i)[:2] for i in range(c.total_steps)] == [
        ("prior", 0),
        ("prior", 1),
        ("semantic", 0),
        ("semantic", 1),
        ("monocular", 0),
        ("monocular", 1),
        ("monocular", 2),
        ("temporal", 0),
    ]


def test_mirrored_frames_keep_an_exact_depth_target(tiny_train_data):
    batch = _collate([FrameDataset(tiny_train_data)[0]], torch.device("cpu"))
    batch["intrinsics"][:, :, 0, 2] += 3.0  # an off-centre principal point must be mirrored too
    mirrored = mirror_frames(batch, torch.tensor([True]))
    torch.testing.assert_close(mirrored["images"], batch["images"].flip(-1))
    w = batch["images"].shape[-1]
    assert float(mirrored["intrinsics"][0, 0, 0, 2]) == w - float(batch["intrinsics"][0, 0, 0, 2])
    target, valid = downsample_depth_to_range(batch["depth"][0], batch["intrinsics"][0])
    target_m, valid_m = downsample_depth_to_range(mirrored["depth"][0], mirrored["intrinsics"][0])
    assert torch.equal(valid_m, valid.flip(-1))
    torch.testing.assert_close(target_m, target.flip(-1), rtol=1e-6, atol=1e-6)
    untouched = mirror_frames(batch, torch.tensor([False]))
    assert all(torch.equal(untouched[k], batch[k]) for k in ("images", "depth", "intrinsics"))


def test_resume_is_exact(tiny_train_data, tmp_path):
    """Train 6 steps (2 prior + 2 monocular + 2 temporal) at once == 1 + (interrupt) 5 more, resumed."""
    kw = dict(prior_steps=2, prior_batch_size=2, monocular_steps=2, temporal_steps=2, clip_length=2)
    full = Trainer(_config(tiny_train_data, tmp_path / "full", **kw))
    full.run()
    part = Trainer(_config(tiny_train_data, tmp_path / "part", max_steps_this_run=1, **kw))
    part.run()
    assert part.step == 1
    resumed = Trainer(_config(tiny_train_data, tmp_path / "part", **kw))
    assert resumed.step == 1
    resumed.run()
    assert resumed.step == 6
    for (k, a), b in zip(full.model.state_dict().items(), resumed.model.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6, msg=k)
    # the shipped checkpoint loads and holds the trained weights
    loaded = load_checkpoint(tmp_path / "part" / "model.pt").model
    for a, b in zip(loaded.state_dict().values(), resumed.model.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize(
    ("field", "other_value"),
    [
        ("freeze_prior", {"freeze_prior": True}),
        ("prior_lr_scale", {"prior_lr_scale": 0.5}),
        ("semantic_steps", {"semantic_steps": 1}),
    ],
)
def test_a_state_written_before_a_new_field_existed_still_resumes(
    tiny_train_data, tmp_path, field, other_value
):
    Trainer(_config(tiny_train_data, tmp_path, monocular_steps=2, max_steps_this_run=1)).run()
    path = tmp_path / "train_state.pt"
    payload = torch.load(path, weights_only=True)
    del payload["config"][field]  # as an older version of the code wrote it
    torch.save(payload, path)
    resumed = Trainer(_config(tiny_train_data, tmp_path, monocular_steps=2))
    assert resumed.step == 1
    resumed.run()  # and it trains on from the old optimiser state
    assert resumed.step == 2
    with pytest.raises(TrainStateError, match=field):  # it counts as its default: not this run
        Trainer(_config(tiny_train_data, tmp_path, monocular_steps=2, **other_value))


def test_resume_refuses_another_config(tiny_train_data, tmp_path):
    Trainer(_config(tiny_train_data, tmp_path, monocular_steps=1)).run()
    with pytest.raises(TrainStateError, match="lr"):
        Trainer(_config(tiny_train_data, tmp_path, monocular_steps=1, lr=1e-3))


def test_config_checks(tiny_train_data, tmp_path):
    with pytest.raises(ValueError, match="temporal fusion"):
        _config(tiny_train_data, tmp_path, preset="gpocc", temporal_steps=2)
    with pytest.raises(ValueError, match="clip_length"):
        _config(tiny_train_data, tmp_path, temporal_steps=2, clip_length=9)
    with pytest.raises(ValueError, match="prior_batch_size"):
        _config(tiny_train_data, tmp_path, prior_steps=2, prior_batch_size=0)
    with pytest.raises(ValueError, match="prior_lr"):
        _config(tiny_train_data, tmp_path, prior_steps=2, prior_lr=0.0)
    with pytest.raises(ValueError, match="semantic_batch_size"):
        _config(tiny_train_data, tmp_path, semantic_steps=2, semantic_batch_size=0)
    with pytest.raises(ValueError, match="semantic_steps"):
        _config(tiny_train_data, tmp_path, semantic_steps=-1)
    with pytest.raises(ValueError, match="semantic_lr"):
        _config(tiny_train_data, tmp_path, semantic_steps=2, semantic_lr=-1.0)
    with pytest.raises(ValueError, match="prior_steps"):
        _config(tiny_train_data, tmp_path, prior_steps=-1)
    with pytest.raises(ValueError, match="freeze_prior"):
        _config(tiny_train_data, tmp_path, prior_steps=2, freeze_prior=True)
    with pytest.raises(ValueError, match="prior_lr_scale"):
        _config(tiny_train_data, tmp_path, prior_lr_scale=0.0)
    with pytest.raises(ValueError, match="prior_lr_scale"):
        _config(tiny_train_data, tmp_path, freeze_prior=True, prior_lr_scale=0.5)
    with pytest.raises(ValueError, match="unknown fields"):
        _config(tiny_train_data, tmp_path, model_overrides={"bogus": 1})
    with pytest.raises(ValueError, match="unknown keys"):
        OccupancyTrainConfig.from_dict({"data_dir": ".", "out_dir": ".", "nope": 1})
    c = _config(tiny_train_data, tmp_path)
    assert OccupancyTrainConfig.from_dict(c.to_dict()).to_dict() == c.to_dict()


def test_cli_maps_the_prior_options_to_the_config():
    from perception.training.cli import config_from_args, parse_args

    base = ["--data-dir", "d", "--out-dir", "o"]
    assert config_from_args(parse_args([*base, "--freeze-prior"])).freeze_prior is True
    assert config_from_args(parse_args(base)).freeze_prior is False
    assert config_from_args(parse_args([*base, "--prior-lr-scale", "0.3"])).prior_lr_scale == 0.3
    assert config_from_args(parse_args(base)).prior_lr_scale == 1.0


def test_cli_flags_are_the_field_names_and_old_names_still_work(caplog):
    from perception.training.cli import DEPRECATED_FLAGS, config_from_args, parse_args

    new = config_from_args(
        parse_args(["--data-dir", "d", "--out-dir", "o", "--warmup-steps", "7", "--num-threads", "2"])
    )
    with caplog.at_level("WARNING"):
        old = config_from_args(parse_args(["--data", "d", "--out", "o", "--warmup", "7", "--threads", "2"]))
    assert old == new and new.warmup_steps == 7 and new.num_threads == 2
    warned = [r.getMessage() for r in caplog.records if "deprecated" in r.getMessage()]
    assert len(warned) == 4 and any("--warmup is deprecated" in m and "--warmup-steps" in m for m in warned)
    assert set(DEPRECATED_FLAGS.values()) <= {f.name for f in dataclasses.fields(OccupancyTrainConfig)}


def test_cli_trains_and_writes_logs(tiny_train_data, tmp_path):
    from perception.training.cli import main

    status = main(
        [
            "--data-dir",
            str(tiny_train_data),
            "--out-dir",
            str(tmp_path),
            "--preset",
            "gpocc_no_ray_sampling",
            "--model-overrides",
            '{"feature_dim": 16, "backbone_widths": [8, 8, 16, 16], "head_hidden": 16}',
            "--monocular-steps",
            "2",
            "--warmup-steps",
            "1",
            "--num-threads",
            "1",
            "--no-progress",
        ]
    )
    assert status == 0
    ckpt = load_checkpoint(tmp_path / "model.pt")
    assert ckpt.config.num_anchors == 1 and ckpt.extra["step"] == 2
    assert any((tmp_path / "tb").iterdir())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, world: int, port: int, config_dict: dict, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world))
    os.environ["LOCAL_RANK"] = str(rank)
    trainer = Trainer(OccupancyTrainConfig.from_dict(config_dict))
    trainer.run()
    torch.save(trainer.model.state_dict(), os.path.join(out, f"rank{rank}.pt"))
    torch.distributed.destroy_process_group()


def test_two_process_ddp_ends_with_identical_weights(tiny_train_data, tmp_path):
    config = _config(
        tiny_train_data,
        tmp_path / "run",
        prior_steps=1,
        prior_batch_size=2,
        semantic_steps=1,
        semantic_batch_size=2,
        monocular_steps=2,
        temporal_steps=1,
        clip_length=2,
        device="cpu",
    )
    mp.spawn(_ddp_worker, args=(2, _free_port(), config.to_dict(), str(tmp_path)), nprocs=2, join=True)
    a = torch.load(tmp_path / "rank0.pt", weights_only=True)
    b = torch.load(tmp_path / "rank1.pt", weights_only=True)
    torch.manual_seed(config.seed)
    init = Trainer(_config(tiny_train_data, tmp_path / "init", monocular_steps=1)).model.state_dict()
    moved = 0
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-6, msg=k)
        moved += int(not torch.allclose(a[k], init[k]))
    assert moved > len(a) // 2  # the weights did train
    assert load_checkpoint(tmp_path / "run" / "model.pt").extra["step"] == 5  # 1 prior + 1 semantic + 2 + 1


def test_train_function_returns_the_checkpoint(tiny_train_data, tmp_path):
    path = train(_config(tiny_train_data, tmp_path, monocular_steps=1, preset="gpocc"))
    assert path == tmp_path / "model.pt" and load_checkpoint(path).config.fusion == "none"


def test_init_from_gpocc_starts_gpocc_pp_where_gpocc_ends(tiny_train_data, tmp_path):
    source = train(_config(tiny_train_data, tmp_path / "gpocc", monocular_steps=2, preset="gpocc"))
    trainer = Trainer(_config(tiny_train_data, tmp_path / "pp", init_checkpoint=str(source)))
    gpocc = load_checkpoint(source).model.train()  # the same mode as the trainer's model
    assert _mean_loss(trainer.model, tiny_train_data) == pytest.approx(
        _mean_loss(gpocc, tiny_train_data), rel=1e-6
    )
    richer = trainer.run()
    with pytest.raises(ValueError, match=f"init_checkpoint {richer}.*lacks"):
        Trainer(_config(tiny_train_data, tmp_path / "back", preset="gpocc", init_checkpoint=str(richer)))


_OPACITY_ROW, _SEMANTIC_ROWS = [7], list(range(8, 19))  # the Gaussian head's output rows (heads.py)


@pytest.mark.parametrize(
    ("weight", "term", "rows", "others"),
    [
        ("opacity_weight", "opacity", _OPACITY_ROW, _SEMANTIC_ROWS),
        ("opacity_sparsity_weight", "opacity_sparsity", _OPACITY_ROW, _SEMANTIC_ROWS),
        ("pixel_semantic_weight", "pixel_semantics", _SEMANTIC_ROWS, _OPACITY_ROW),
    ],
)
def test_the_training_step_adds_an_extra_term_only_when_weighted(tiny_train_data, weight, term, rows, others):
    torch.manual_seed(0)
    splat = SplatConfig(opacity_geometry=weight == "opacity_sparsity_weight")  # the sparsity needs it
    model = GPOccModel(preset("gpocc", **TINY_MODEL, splat=splat))
    batch = _collate([FrameDataset(tiny_train_data)[0]], torch.device("cpu"))
    assert batch["labels"].shape == batch["depth"].shape  # [B, T, H, W] rendered class ids
    plain_loss, plain = TrainingStep(model, LossConfig())(batch, temporal=False)
    assert term not in plain
    loss, terms = TrainingStep(model, dataclasses.replace(LossConfig(), **{weight: 0.5}))(
        batch, temporal=False
    )
    assert float(terms[term]) > 0
    torch.testing.assert_close(loss, plain_loss + 0.5 * terms[term], atol=1e-5, rtol=1e-5)
    (loss - plain_loss).backward()  # the same forward twice: the gradient of the term alone
    grad = model.gaussian_head.mlp.out.weight.grad
    assert float(grad[rows].abs().sum()) > 0  # the term trains its own logits ...
    assert float(grad[others].abs().max()) < 1e-6  # ... and not the others
    if term == "opacity_sparsity":  # the mean opacity of the frame's Gaussians
        with torch.no_grad():
            out = model(*(batch[k] for k in ("images", "intrinsics", "cam_to_world", "depth")))
        opacities = torch.cat([g.opacities for row in out.gaussians_world for g in row])
        torch.testing.assert_close(terms[term], opacities.mean().detach(), atol=1e-6, rtol=1e-6)
        with pytest.raises(ValueError, match="opacity_geometry"):  # without it nothing holds them up
            TrainingStep(GPOccModel(preset("gpocc", **TINY_MODEL)), LossConfig(opacity_sparsity_weight=1.0))
        # the occluded form reads the model's K: the frame's Gaussians are whole rays, front to back
        occluded = LossConfig(opacity_sparsity_weight=1.0, opacity_sparsity="log_occluded")
        _, terms_occ = TrainingStep(model, occluded)(batch, temporal=False)
        k = model.config.num_anchors
        expected = opacity_sparsity(
            [g.opacities for row in out.gaussians_world for g in row], "log_occluded", k
        )
        torch.testing.assert_close(terms_occ[term], expected.detach(), atol=1e-6, rtol=1e-6)
        assert 0 < float(terms_occ[term]) < float(opacity_sparsity([opacities], "log"))
        one_anchor = GPOccModel(preset("gpocc", **{**TINY_MODEL, "num_anchors": 1}, splat=splat))
        with pytest.raises(ValueError, match="num_anchors=1"):
            TrainingStep(one_anchor, occluded)
    if term == "pixel_semantics":  # a data set without class images is a clear error
        config = dataclasses.replace(LossConfig(), pixel_semantic_weight=1.0)
        with pytest.raises(ValueError, match="rendered class images"):
            TrainingStep(model, config)({k: v for k, v in batch.items() if k != "labels"}, temporal=False)


def test_a_fine_tune_carries_the_mapper_rule_of_its_init_checkpoint(tiny_train_data, tmp_path):
    source = train(_config(tiny_train_data, tmp_path / "a", monocular_steps=1, preset="gpocc"))
    assert load_checkpoint(source).mapper_defaults == {}  # a run from scratch has no rule
    ruled = tmp_path / "ruled.pt"
    rule = {"occupancy_threshold": 0.65, "anchors_per_ray": 4}
    save_checkpoint(ruled, load_checkpoint(source).model, mapper_defaults=rule)
    tuned = load_checkpoint(
        train(
            _config(
                tiny_train_data, tmp_path / "b", monocular_steps=1, preset="gpocc", init_checkpoint=str(ruled)
            )
        )
    )
    assert tuned.mapper_defaults == rule and tuned.extra["mapper_defaults_from"] == str(ruled)


def test_modules_new_to_the_init_checkpoint_train_at_their_own_rate(tiny_train_data, tmp_path):
    source = train(_config(tiny_train_data, tmp_path / "gpocc", monocular_steps=1, preset="gpocc"))
    same = Trainer(_config(tiny_train_data, tmp_path / "one", init_checkpoint=str(source)))
    assert len(same.optimizer.param_groups) == 1  # fresh_lr_scale 1: one rate
    trainer = Trainer(
        _config(
            tiny_train_data,
            tmp_path / "pp",
            init_checkpoint=str(source),
            fresh_lr_scale=10.0,
            prior_lr_scale=0.5,
        )
    )
    assert trainer.fresh_modules == ["fusion", "offset_head"]
    rest, prior, fresh = trainer.optimizer.param_groups
    n_fresh = sum(
        p.numel() for m in (trainer.model.fusion, trainer.model.offset_head) for p in m.parameters()
    )
    assert sum(p.numel() for p in fresh["params"]) == n_fresh
    assert sum(p.numel() for p in prior["params"]) == sum(p.numel() for p in trainer.model.prior.parameters())
    trainer.train_step()
    assert fresh["lr"] == pytest.approx(10.0 * rest["lr"]) and prior["lr"] == pytest.approx(0.5 * rest["lr"])
    with pytest.raises(ValueError, match="fresh_lr_scale"):
        _config(tiny_train_data, tmp_path, fresh_lr_scale=0.0)


def _pixel_loss(model, data) -> float:
    ds = FrameDataset(data)
    with torch.no_grad():
        return float(
            sum(
                SemanticStep(model, LossConfig())(_collate([ds[i]], torch.device("cpu")))[0]
                for i in range(len(ds))
            )
        )


def test_semantic_stage_trains_the_class_logits_and_lowers_the_pixel_loss(tiny_train_data, tmp_path):
    trainer = Trainer(
        _config(
            tiny_train_data,
            tmp_path,
            preset="gpocc",
            semantic_steps=30,
            semantic_batch_size=2,
            monocular_steps=0,
            checkpoint_every=1000,
        )
    )
    before_state = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    before = _pixel_loss(trainer.model, tiny_train_data)
    trainer.run()
    after = _pixel_loss(trainer.model, tiny_train_data)
    assert after < 0.8 * before
    state = trainer.model.state_dict()
    assert any(
        not torch.equal(state[k], before_state[k]) for k in state if k.startswith("prior.")
    )  # the backbone learns the classes too
    trainer.model.zero_grad(set_to_none=True)
    loss, _ = SemanticStep(trainer.model, LossConfig())(
        _collate([FrameDataset(tiny_train_data)[0]], torch.device("cpu"))
    )
    loss.backward()
    grad = trainer.model.gaussian_head.mlp.out.weight.grad
    assert float(grad[_SEMANTIC_ROWS].abs().sum()) > 0  # the class logits train ...
    assert float(grad[_OPACITY_ROW].abs().max()) == 0.0  # ... not the opacity ...
    sampler = dict(trainer.model.sampler.named_parameters())
    assert sampler.pop("embedding").grad is not None
    assert sampler and all(p.grad is None for p in sampler.values())  # ... nor the anchors' extent


def test_semantic_and_depth_are_the_forward_passes(tiny_train_data):
    torch.manual_seed(0)
    model = GPOccModel(preset("gpocc_pp", **TINY_MODEL)).train()
    batch = _collate([FrameDataset(tiny_train_data)[i] for i in range(2)], torch.device("cpu"))
    keys = ("images", "intrinsics", "cam_to_world", "depth")
    logits, pred = model.semantic_and_depth(*(batch[k] for k in keys))  # [B, T, h, w, K, C-1]
    out = model(*(batch[k] for k in keys))
    torch.testing.assert_close(pred, out.predicted_depth)
    b, t, h, w = out.depth.shape
    assert logits.shape[:4] == (b, t, h, w)
    for bi in range(b):
        for ti in range(t):
            torch.testing.assert_close(
                logits[bi, ti].reshape(-1, logits.shape[-1]), out.gaussians_world[bi][ti].semantics
            )


def test_semantic_stage_needs_class_images(tiny_train_data):
    model = GPOccModel(preset("gpocc", **TINY_MODEL))
    batch = _collate([FrameDataset(tiny_train_data)[0]], torch.device("cpu"))
    with pytest.raises(ValueError, match="semantic_steps"):
        SemanticStep(model, LossConfig())({k: v for k, v in batch.items() if k != "labels"})


def test_semantic_stage_has_its_own_peak_lr(tiny_train_data, tmp_path):
    c = _config(
        tiny_train_data, tmp_path, semantic_steps=2, semantic_lr=5e-3, monocular_steps=1, warmup_steps=0
    )
    trainer = Trainer(c)
    assert trainer.train_step()["lr"] == pytest.approx(5e-3)  # the semantic stage's first step
    trainer.train_step()
    assert trainer.train_step()["lr"] == pytest.approx(c.lr)  # the monocular stage's own peak


def test_mirrored_frames_keep_every_ray_s_world_direction(tiny_train_data):
    batch = _collate([FrameDataset(tiny_train_data)[0]], torch.device("cpu"))
    mirrored = mirror_frames(batch, torch.tensor([True]))
    h, w = batch["images"].shape[-2:]
    rays = camera_rays(batch["intrinsics"][0, 0], h, w)  # [H, W, 3] camera
    rays_m = camera_rays(mirrored["intrinsics"][0, 0], h, w)
    world = rays @ batch["cam_to_world"][0, 0, :3, :3].T
    world_m = rays_m @ mirrored["cam_to_world"][0, 0, :3, :3].T
    # mirrored pixel (v, W-1-u) looks along the original pixel (v, u)'s world ray
    torch.testing.assert_close(world_m.flip(1), world, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(mirrored["cam_to_world"][..., :3, 3], batch["cam_to_world"][..., :3, 3])


def test_prior_stage_reads_the_extra_data_sets_and_trains_only_a_mono_depth_net(tiny_train_data, tmp_path):
    config = _config(
        tiny_train_data,
        tmp_path,
        model_overrides={**TINY_MODEL, "prior": "mono_depth", "mono_depth_widths": (8, 8, 16, 16, 16)},
        prior_steps=3,
        prior_batch_size=2,
        monocular_steps=0,
        prior_data_dirs=(str(tiny_train_data),),
        loss=LossConfig(depth_loss="log_l1"),
    )
    trainer = Trainer(config)
    assert len(trainer.datasets["prior"]) == 2 * len(FrameDataset(tiny_train_data))
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.run()
    changed = {k for k, v in trainer.model.state_dict().items() if not torch.equal(v, before[k])}
    assert changed and all(k.startswith("prior.depth_net.") for k in changed), sorted(changed)[:5]
    assert OccupancyTrainConfig.from_dict(config.to_dict()).to_dict() == config.to_dict()
    with pytest.raises(ValueError, match="prior_data_dirs needs prior_steps > 0"):
        _config(tiny_train_data, tmp_path, prior_data_dirs=(str(tiny_train_data),))


def test_a_mono_depth_model_warm_starts_from_a_sensor_depth_one_and_trains(tiny_train_data, tmp_path):
    source = GPOccModel(preset("gpocc_pp", prior="sensor_depth", **TINY_MODEL))
    save_checkpoint(tmp_path / "rgbd.pt", source)
    overrides = {**TINY_MODEL, "prior": "mono_depth", "mono_depth_widths": (8, 8, 16, 16, 16)}
    trainer = Trainer(
        _config(
            tiny_train_data,
            tmp_path / "run",
            model_overrides=overrides,
            init_checkpoint=str(tmp_path / "rgbd.pt"),
            monocular_steps=2,
            prior_lr_scale=0.5,
            fresh_lr_scale=3.0,
        )
    )
    assert trainer.fresh_modules == ["prior.depth_net"]
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.run()
    changed = {k for k, v in trainer.model.state_dict().items() if not torch.equal(v, before[k])}
    assert any(k.startswith("prior.depth_net.") for k in changed)  # the depth term trains it
    assert any(k.startswith("gaussian_head.") for k in changed)
