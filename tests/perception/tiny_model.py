"""The tiny model configuration the data, training and evaluation tests share (fast on a CPU)."""

from __future__ import annotations

TINY_MODEL = {
    "feature_dim": 16,
    "backbone_widths": (8, 8, 16, 16),
    "head_hidden": 16,
    "num_anchors": 2,
    "fusion_heads": 2,
    "fusion_blocks": 1,
    "cache_window": 4,
}
