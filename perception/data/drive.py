"""Driving sequences for GPOcc++'s outdoor setting: the six surround views per step and the ego-grid ground truth.

A sequence is one route of ``GPOcc/DriveLaneFollow-v0`` through a street scene, driven by the env's
gap-keeping lane follower (:meth:`~gpocc_env.envs.drive.env.DriveEnv.expert_action`) for
``frames`` steps (0.5 s apart, the nuScenes keyframe rate). The shards and the manifest are the
indoor data set's (:mod:`perception.data.shards`: same zip layout, same determinism, the manifest's
``config`` says ``"kind": "drive"``); the per-sequence arrays are :data:`DRIVE_SEQUENCE_KEYS`,
``C`` = 6 cameras in the rig's order (front, front-left, front-right, back, back-left, back-right).

    python -m perception.data.drive --split train --num-scenes 4 --frames 20 --out-dir /work/gpocc_data/drive_train
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from gpocc_env.core.cli import add_debug_flag, run_cli
from gpocc_env.core.config import StrictConfig
from gpocc_env.core.config_flags import add_config_flags, config_from_flags
from perception.data.shards import (
    DATASET_FORMAT,
    DATASET_FORMAT_VERSION,
    shard_name,
    write_manifest,
    write_shard,
)

logger = logging.getLogger(__name__)

DRIVE_SEQUENCE_KEYS: dict[str, str] = {
    "rgb": "uint8",  # [T, C, H, W, 3]
    "depth": "float32",  # [T, C, H, W] z-depth, metres, 0 = nothing within zfar
    "labels": "uint8",  # [T, C, H, W] rendered outdoor class ids (only an oracle reads them)
    "intrinsics": "float32",  # [T, C, 3, 3] pixels
    "cam_to_world": "float32",  # [T, C, 4, 4] OpenCV camera to world
    "ego_pose": "float32",  # [T, 3] ego x, y (m, world) and heading (rad)
    "ego_grid_to_world": "float64",  # [T, 4, 4] ego grid frame (metres, corner at 0) to world
    "ego_labels": "uint8",  # [T, X, Y, Z] ground-truth outdoor class ids on the ego grid
    "scene_index": "int64",  # [] index of the street scene in its split
}


@dataclass(frozen=True)
class DriveDatasetConfig(StrictConfig):
    """Attributes:
    split: Street split (``train`` / ``val`` / ``test``).
    num_scenes: Sequences, one per scene, scenes ``first_scene ..``.
    out_dir: Output folder.
    first_scene: Index of the first scene in the split.
    frames: Steps (frames of six views) per sequence.
    width: Image width, pixels.
    height: Image height, pixels.
    ego_grid: ``"small"`` (100 x 100 x 16) or ``"surroundocc"`` (the paper's 200 x 200 x 16).
    seed: Route seed of sequence 0 (sequence k uses ``seed + k``).
    sequences_per_shard: Sequences per shard file.
    """

    split: Literal["train", "val", "test"]
    num_scenes: int
    out_dir: str
    first_scene: int = 0
    frames: int = 20
    width: int = 176
    height: int = 96
    ego_grid: Literal["small", "surroundocc"] = "small"
    seed: int = 0
    sequences_per_shard: int = 2

    def __post_init__(self) -> None:
        for name in ("num_scenes", "frames", "width", "height", "sequences_per_shard"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(
                    f"DriveDatasetConfig.{name} must be an int >= 1, got {getattr(self, name)!r}"
                )
        if self.ego_grid not in ("small", "surroundocc"):
            raise ValueError(
                f"DriveDatasetConfig.ego_grid must be 'small' or 'surroundocc', got {self.ego_grid!r}"
            )


def build_drive_sequence(config: DriveDatasetConfig, sequence: int) -> dict[str, np.ndarray]:
    """Drive and record sequence ``sequence`` of ``config`` (scene ``first_scene + sequence``)."""
    import gymnasium as gym

    import gpocc_env  # noqa: F401  (registers the ids)

    env = gym.make(
        "GPOcc/DriveLaneFollow-v0",
        split=config.split,
        scene_index=config.first_scene + sequence,
        camera={"width": config.width, "height": config.height},
        mapper=None,
        observation_keys=("pose",),
        ego_grid=config.ego_grid,
        info_metrics=False,
        reward={"occupancy": 0.0},
        record_frames=True,
    )
    base = env.unwrapped
    out: dict[str, list[np.ndarray]] = {k: [] for k in DRIVE_SEQUENCE_KEYS if k != "scene_index"}
    try:
        env.reset(seed=config.seed + sequence)
        for step in range(config.frames):
            if step > 0:
                _, _, terminated, _, _ = env.step(base.expert_action())
                if terminated:  # the route ended (or a collision): the sequence is shorter
                    break
            frames = base.frames
            out["rgb"].append(np.stack([f.rgb for f in frames]))
            out["depth"].append(np.stack([f.depth for f in frames]))
            out["labels"].append(np.stack([f.labels for f in frames]))
            out["intrinsics"].append(np.stack([f.intrinsics.matrix for f in frames]))
            out["cam_to_world"].append(np.stack([f.cam_to_world for f in frames]))
            out["ego_pose"].append(np.array([base._ego.x, base._ego.y, base._ego.yaw]))
            out["ego_grid_to_world"].append(base.ego_grid().grid_to_world)
            out["ego_labels"].append(base.ground_truth())
    finally:
        env.close()
    arrays = {k: np.stack(v) for k, v in out.items()}
    arrays["scene_index"] = np.asarray(config.first_scene + sequence, dtype=np.int64)
    return {k: np.ascontiguousarray(arrays[k], dtype=dt) for k, dt in DRIVE_SEQUENCE_KEYS.items()}


def build_drive_dataset(config: DriveDatasetConfig) -> Path:
    """Build every sequence in this process, write the shards and the manifest; returns the manifest path."""
    root = Path(config.out_dir)
    shards = []
    frames = 0
    for first in range(0, config.num_scenes, config.sequences_per_shard):
        seqs = {
            k: build_drive_sequence(config, k)
            for k in range(first, min(first + config.sequences_per_shard, config.num_scenes))
        }
        frames += sum(len(s["ego_pose"]) for s in seqs.values())
        index = first // config.sequences_per_shard
        digest = write_shard(root / shard_name(index), seqs)
        shards.append({"file": shard_name(index), "sha256": digest, "sequences": sorted(seqs)})
        logger.info("wrote %s (%d sequences)", shard_name(index), len(seqs))
    content = {k: v for k, v in asdict(config).items() if k != "out_dir"}
    manifest = {
        "format": DATASET_FORMAT,
        "format_version": DATASET_FORMAT_VERSION,
        "complete": True,
        "config": {"kind": "drive", **json.loads(json.dumps(content))},
        "num_sequences": config.num_scenes,
        "num_frames": frames,
        "shards": shards,
    }
    return write_manifest(root, manifest)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m perception.data.drive", description=__doc__.split("\n")[0])
    add_config_flags(p, DriveDatasetConfig, aliases={"--out": "out_dir"})
    add_debug_flag(p)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")

    def body() -> None:
        config = config_from_flags(
            DriveDatasetConfig, a, [f.name for f in dataclasses.fields(DriveDatasetConfig)]
        )
        print(f"wrote {build_drive_dataset(config)}")

    return run_cli(body, p, a.debug)


if __name__ == "__main__":
    raise SystemExit(main())
