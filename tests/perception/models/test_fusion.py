from __future__ import annotations

import pytest
import torch

from perception.models.fusion import RayConditionedFusion, temporal_frame_mask


def _inputs(tiny_batch, b=2, t=5, c=16, h=8, w=8, seed=0):
    _, intrinsics, cam_to_world, _ = tiny_batch(b=b, t=t, h=4 * h, w=4 * w, seed=seed, dtype=torch.float64)
    gen = torch.Generator().manual_seed(seed + 1)
    feats = torch.randn(b, t, c, h, w, generator=gen, dtype=torch.float64)
    return feats, intrinsics, cam_to_world


def _fusion(mode="temporal", pool=2, window=3, c=16):
    torch.manual_seed(0)
    return RayConditionedFusion(c, blocks=2, heads=2, pool=pool, window=window, mode=mode).double().eval()


def test_temporal_mask_is_causal_and_bounded():
    m = temporal_frame_mask(torch.tensor([0, 1, 2, 3]), window=2)
    expected = torch.tensor([[1, 0, 0, 0], [1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 1, 1]], dtype=torch.bool)
    assert torch.equal(m, expected)
    rig = temporal_frame_mask(torch.tensor([0, 0, 1, 1]), window=8)
    assert rig[0, 1] and rig[1, 0] and not rig[0, 2] and rig[3, 0]


@pytest.mark.parametrize("pool", [1, 2])
def test_streaming_equals_whole_sequence_beyond_the_window(tiny_batch, pool):
    fusion = _fusion(pool=pool, window=3)
    feats, K, c2w = _inputs(tiny_batch, t=6)
    with torch.no_grad():
        whole = fusion(feats, K, c2w)
        cache = fusion.new_cache()
        steps = [
            fusion.stream(feats[:, i : i + 1], K[:, i : i + 1], c2w[:, i : i + 1], cache) for i in range(6)
        ]
    torch.testing.assert_close(torch.cat(steps, 1), whole, atol=1e-10, rtol=1e-10)
    assert cache.num_cached_steps() == 2  # window - 1: the per-step cost stays flat
    assert cache.steps == 6


def test_streaming_rig_steps_equals_whole_sequence_with_step_ids(tiny_batch):
    fusion = _fusion(window=2)
    feats, K, c2w = _inputs(tiny_batch, t=6)
    step_ids = torch.tensor([0, 0, 1, 1, 2, 2])
    with torch.no_grad():
        whole = fusion(feats, K, c2w, step_ids)
        cache = fusion.new_cache()
        steps = [
            fusion.stream(feats[:, s : s + 2], K[:, s : s + 2], c2w[:, s : s + 2], cache) for s in (0, 2, 4)
        ]
    torch.testing.assert_close(torch.cat(steps, 1), whole, atol=1e-10, rtol=1e-10)


def test_temporal_output_ignores_the_future_and_multiview_does_not(tiny_batch):
    feats, K, c2w = _inputs(tiny_batch, t=3)
    changed = feats.clone()
    changed[:, 2] += torch.randn(
        changed[:, 2].shape, generator=torch.Generator().manual_seed(5), dtype=changed.dtype
    )
    with torch.no_grad():
        temporal = _fusion("temporal", window=8)
        a, b = temporal(feats, K, c2w), temporal(changed, K, c2w)
        torch.testing.assert_close(a[:, :2], b[:, :2])
        assert not torch.allclose(a[:, 2], b[:, 2])
        multiview = _fusion("multiview")
        a, b = multiview(feats, K, c2w), multiview(changed, K, c2w)
        assert not torch.allclose(a[:, 0], b[:, 0])


def test_multiview_frames_are_permutation_equivariant(tiny_batch):
    feats, K, c2w = _inputs(tiny_batch, t=3)
    perm = torch.tensor([2, 0, 1])
    fusion = _fusion("multiview")
    with torch.no_grad():
        out = fusion(feats, K, c2w)
        out_perm = fusion(feats[:, perm], K[:, perm], c2w[:, perm])
    torch.testing.assert_close(out_perm, out[:, perm])


def test_camera_pose_conditions_the_output(tiny_batch):
    feats, K, c2w = _inputs(tiny_batch, t=2)
    moved = c2w.clone()
    moved[:, 1, :3, 3] += torch.tensor([0.5, 0.0, 0.0], dtype=moved.dtype)
    fusion = _fusion()
    with torch.no_grad():
        assert not torch.allclose(fusion(feats, K, c2w)[:, 1], fusion(feats, K, moved)[:, 1])


def test_stream_rejects_a_changed_batch_size(tiny_batch):
    fusion = _fusion()
    feats, K, c2w = _inputs(tiny_batch, b=2, t=1)
    cache = fusion.new_cache()
    with torch.no_grad():
        fusion.stream(feats, K, c2w, cache)
        with pytest.raises(ValueError, match="batch size"):
            fusion.stream(feats[:1], K[:1], c2w[:1], cache)
