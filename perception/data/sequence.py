"""One sequence of the data set: a scene's walk (scripted, or a trained policy's), rendered, with its ground truth.

Per frame (Occ-ScanNet): RGB, z-depth, rendered labels, intrinsics, camera-to-world pose, the local 60 x 60 x 36
grid's pose and labels and its frustum mask. Per sequence (EmbodiedOcc-ScanNet): the scene grid,
its labels, and each frame's observed mask on it (packed bits), whose union the embodied protocol
scores.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gpocc_env.core.grid import VoxelGridSpec, local_grid_for_pose
from gpocc_env.render import SceneRenderer
from gpocc_env.scenes import SemanticScene, scene_for_split
from gpocc_env.scenes.randomize import randomize_scene
from gpocc_env.voxels import frustum_mask, observed_mask, sample_local_grid, voxelize_scene
from perception.data.config import FOREIGN_SPLIT, DatasetConfig
from perception.data.randomize import draw_sequence, randomization_rng
from perception.data.walk import WalkConfig, scripted_walk

# Arrays of one sequence, in the order a shard stores them (name -> dtype).
SEQUENCE_KEYS: dict[str, str] = {
    "rgb": "uint8",  # [T, H, W, 3]
    "depth": "float32",  # [T, H, W] z-depth, metres, 0 = no hit
    "labels": "uint8",  # [T, H, W] rendered class ids (only the oracle baseline reads them)
    "intrinsics": "float32",  # [T, 3, 3] pixels
    "cam_to_world": "float32",  # [T, 4, 4] OpenCV camera to world
    "local_grid_to_world": "float64",  # [T, 4, 4] local grid frame (metres, corner at 0) to world
    "local_labels": "uint8",  # [T, 60, 60, 36] class ids, 255 outside the scene grid
    "frustum_bits": "uint8",  # [T, ceil(60*60*36 / 8)] packed frustum masks
    "scene_grid_to_world": "float64",  # [4, 4] scene grid frame to world (rotation identity)
    "scene_shape": "int64",  # [3]
    "scene_labels": "uint8",  # [X, Y, Z]
    "observed_bits": "uint8",  # [T, ceil(X*Y*Z / 8)] packed observed masks on the scene grid
    "scene_index": "int64",  # [1] index of the scene in its split
}


def _sequence_rng(seed: int, sequence: int) -> np.random.Generator:
    # One stream per (seed, sequence): a sequence's content never depends on the shard or worker.
    return np.random.default_rng([int(seed), int(sequence)])


def build_sequence(config: DatasetConfig, sequence: int) -> dict[str, np.ndarray]:
    """Render and label sequence ``sequence`` of ``config`` (scene ``first_scene + sequence``).

    Returns:
        The arrays of :data:`SEQUENCE_KEYS`.
    """
    scene_index = config.first_scene + sequence
    scene = _split_scene(config.split, scene_index)
    camera_height = config.camera_height
    draw = None
    if config.randomize is not None:
        # Its own stream: the walk's stream and the generator's stay those of a plain build.
        r_rng = randomization_rng(config.seed, sequence)
        if r_rng.random() >= config.randomize.probability:
            config = dataclasses.replace(config, randomize=None)
    if config.randomize is not None:
        draw = draw_sequence(r_rng, config.randomize)
        scene = randomize_scene(scene, r_rng, config.randomize.scene)
        camera_height = draw.camera_height
    camera = config.camera(draw)
    occ = voxelize_scene(scene)
    rng = _sequence_rng(config.seed, sequence)
    pitch = math.radians(float(rng.uniform(*config.pitch_deg_range)))
    if draw is not None:
        pitch = draw.pitch_rad
    walk = WalkConfig(
        num_frames=config.frames_per_sequence,
        frames_between=config.frames_between,
        pitch_rad=pitch,
        camera_height=camera_height,
    )
    if config.walk == "policy":
        from perception.data.policy_walk import policy_walk  # lazy: the agents package, SB3

        poses = policy_walk(scene, rng, walk, str(config.policy), config.policy_actions)
    else:
        poses = scripted_walk(scene, rng, walk)
    intr = camera.camera_intrinsics()
    t = len(poses)
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("rgb", "depth", "labels", "local_grid_to_world", "local_labels")
    }
    out.update(frustum_bits=[], observed_bits=[])
    with SceneRenderer(scene, camera) as renderer:
        for pose in poses:
            img = renderer.render(pose, modes=("rgb", "depth", "labels"))
            local = local_grid_for_pose(pose, scene.floor_z)
            out["rgb"].append(img.rgb)
            out["depth"].append(img.depth.astype(np.float32))
            out["labels"].append(img.labels)
            out["local_grid_to_world"].append(local.grid_to_world)
            out["local_labels"].append(sample_local_grid(occ, local))
            out["frustum_bits"].append(np.packbits(frustum_mask(local, intr, pose).reshape(-1)))
            out["observed_bits"].append(
                np.packbits(observed_mask(occ.grid, img.depth, intr, pose).reshape(-1))
            )
    arrays = {k: np.stack(v) for k, v in out.items()}
    arrays["intrinsics"] = np.repeat(intr.matrix[None].astype(np.float32), t, axis=0)
    arrays["cam_to_world"] = poses.astype(np.float32)
    arrays["scene_grid_to_world"] = occ.grid.grid_to_world
    arrays["scene_shape"] = np.asarray(occ.grid.shape, dtype=np.int64)
    arrays["scene_labels"] = np.ascontiguousarray(occ.labels)
    arrays["scene_index"] = np.asarray(scene_index, dtype=np.int64)
    return {k: np.ascontiguousarray(arrays[k], dtype=dt) for k, dt in SEQUENCE_KEYS.items()}


def _split_scene(split: str, index: int) -> SemanticScene:
    """Scene ``index`` of a generator split or of the foreign scenes."""
    if split == FOREIGN_SPLIT:
        from gpocc_env.scenes.foreign import foreign_scene

        return foreign_scene(index)
    return scene_for_split(split, index)


def grid_from_transform(
    grid_to_world: np.ndarray,  # [4, 4] grid frame to world
    shape: tuple[int, int, int],
    voxel_size: float,
) -> VoxelGridSpec:
    """The :class:`VoxelGridSpec` a stored ``grid_to_world`` describes."""
    g = np.asarray(grid_to_world, dtype=np.float64)
    return VoxelGridSpec(origin=g[:3, 3], voxel_size=voxel_size, shape=shape, rotation=g[:3, :3])


def unpack_mask(bits: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:  # bits: [..., ceil(N / 8)]
    """Inverse of ``np.packbits(mask.reshape(-1))`` for one or a stack of masks of ``shape``."""
    n = int(np.prod(shape))
    flat = np.unpackbits(bits, axis=-1, count=n).astype(bool)
    return flat.reshape(*bits.shape[:-1], *shape)
