"""Scene tour: render a scene from a few free poses and draw its ground truth.

Writes into ``--out`` (default ``outputs/tour``), for every pose ``i``: ``rgb_<i>.png``,
``depth_<i>.png`` (colour-mapped z-depth, black = no hit) and ``labels_<i>.png`` (class colours),
plus ``topdown_gt.png``: the class of the highest occupied voxel of every column of the scene grid,
ceiling left out (it would hide everything), with the tour's camera positions as white dots. Prints
the volume of every class (m^3) as a table.

Usage:
    python -m gpocc_env.cli.tour [--scene studio] [--poses 4] [--size 256] [--out outputs/tour]
        [--scene-options '{"up_axis": "auto", "unit_scale": 0.01}']
"""

from __future__ import annotations

import argparse
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gpocc_env.core.camera import pose_from_yaw_pitch
from gpocc_env.core.classes import ClassId, colorize
from gpocc_env.core.cli import add_debug_flag, json_object_arg, run_cli
from gpocc_env.render import RenderConfig, SceneRenderer
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels import SceneOccupancy, voxelize_scene

logger = logging.getLogger(__name__)

CAMERA_HEIGHT = 1.25  # metres above the floor (a person-height robot camera)
CLEARANCE = 0.25  # metres of free space the camera position needs around it


@dataclass
class TourResult:
    """What :func:`run_tour` wrote and measured."""

    scene_name: str
    out_dir: Path
    poses: list[np.ndarray]
    images: list[Path] = field(default_factory=list)
    class_volumes: dict[str, float] = field(default_factory=dict)


def default_scene_spec() -> str:
    """The first bundled scene (``studio`` when present), else the procedural scene of seed 0."""
    from gpocc_env.scenes import list_bundled_scenes

    names = list_bundled_scenes()
    return "studio" if "studio" in names else (names[0] if names else "seed:0")


def free_positions(scene: SemanticScene, occ: SceneOccupancy, spacing: float = 0.25) -> np.ndarray:
    """``[N, 2]`` world xy on the navigable floor with no occupied voxel within :data:`CLEARANCE`
    between 0.2 m and 1.8 m above the floor."""
    grid = occ.grid
    lo, hi = scene.bounds
    xs = np.arange(lo[0] + spacing / 2, hi[0], spacing)
    ys = np.arange(lo[1] + spacing / 2, hi[1], spacing)
    xy = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    xy = xy[scene.contains_xy(xy)]
    k_lo = max(0, int((scene.floor_z + 0.2 - grid.origin[2]) / grid.voxel_size))
    k_hi = min(grid.shape[2], math.ceil((scene.floor_z + 1.8 - grid.origin[2]) / grid.voxel_size))
    column_blocked = (occ.labels[:, :, k_lo:k_hi] != 0).any(axis=2)  # [X, Y]
    r = math.ceil(CLEARANCE / grid.voxel_size)
    ij = np.floor((xy - grid.origin[:2]) / grid.voxel_size).astype(np.int64)
    ok = np.ones(len(xy), dtype=bool)
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            if di * di + dj * dj > r * r:
                continue
            ii = np.clip(ij[:, 0] + di, 0, grid.shape[0] - 1)
            jj = np.clip(ij[:, 1] + dj, 0, grid.shape[1] - 1)
            ok &= ~column_blocked[ii, jj]
    return xy[ok]


def tour_poses(scene: SemanticScene, occ: SceneOccupancy, num_poses: int, seed: int = 0) -> list[np.ndarray]:
    """``num_poses`` spread-out free camera poses (farthest-point order), each looking at the scene's centre."""
    xy = free_positions(scene, occ)
    if len(xy) == 0:
        raise ValueError(
            f"scene {scene.name!r}: no free floor position with {CLEARANCE} m clearance for the tour"
        )
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(len(xy)))]
    dist = np.linalg.norm(xy - xy[chosen[0]], axis=1)
    while len(chosen) < min(num_poses, len(xy)):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(xy - xy[chosen[-1]], axis=1))
    centre = scene.bounds.mean(axis=0)[:2]
    poses = []
    for n, i in enumerate(chosen):
        to_centre = centre - xy[i]
        yaw = (
            math.atan2(to_centre[1], to_centre[0])
            if np.linalg.norm(to_centre) > 0.5
            else 2 * math.pi * n / num_poses
        )
        position = np.array([xy[i, 0], xy[i, 1], scene.floor_z + CAMERA_HEIGHT])
        poses.append(pose_from_yaw_pitch(position, yaw, pitch=-0.25))
    return poses


def colorize_depth(depth: np.ndarray, max_depth: float | None = None) -> np.ndarray:
    """``[H, W]`` z-depth -> ``[H, W, 3]`` uint8 (matplotlib ``turbo``; black where depth is 0)."""
    from matplotlib import colormaps

    valid = depth > 0
    top = max_depth if max_depth is not None else (float(depth[valid].max()) if valid.any() else 1.0)
    rgb = (colormaps["turbo"](np.clip(depth / max(top, 1e-6), 0, 1))[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def top_down_map(occ: SceneOccupancy, ignore_ceiling: bool = True) -> np.ndarray:
    """``[Y, X]`` uint8 class of the highest occupied voxel of each column (row 0 = largest y, north up)."""
    labels = np.asarray(occ.labels)
    if ignore_ceiling:
        labels = np.where(labels == ClassId.CEILING, 0, labels)
    occupied = labels != 0
    top = occupied.shape[2] - 1 - np.argmax(occupied[:, :, ::-1], axis=2)  # [X, Y]
    cls = np.take_along_axis(labels, top[:, :, None], axis=2)[:, :, 0]
    cls[~occupied.any(axis=2)] = 0
    return cls.T[::-1]


def _save(path: Path, image: np.ndarray, scale: int = 1) -> Path:
    from PIL import Image

    img = Image.fromarray(image)
    if scale > 1:
        img = img.resize((image.shape[1] * scale, image.shape[0] * scale), Image.NEAREST)
    img.save(path)
    return path


def format_volume_table(volumes: dict[str, float]) -> str:
    """The class volumes as an aligned text table (m^3), largest first, with the total."""
    rows = sorted(((k, v) for k, v in volumes.items() if v > 0), key=lambda kv: -kv[1])
    width = max([len(k) for k, _ in rows] + [5])
    lines = [f"{'class':<{width}}  volume (m^3)", "-" * (width + 14)]
    lines += [f"{k:<{width}}  {v:12.3f}" for k, v in rows]
    lines += ["-" * (width + 14), f"{'total':<{width}}  {sum(v for _, v in rows):12.3f}"]
    return "\n".join(lines)


def run_tour(
    scene: SemanticScene | str | None = None,
    out_dir: str | Path = "outputs/tour",
    num_poses: int = 4,
    image_size: int = 256,
    seed: int = 0,
    scene_options: dict | None = None,
) -> TourResult:
    """Render ``scene`` from ``num_poses`` free poses and write the images and the top-down map.

    Args:
        scene: A scene or a spec for :func:`gpocc_env.scenes.resolve_scene`; default
            :func:`default_scene_spec`.
        out_dir: Output folder (created).
        num_poses: Number of camera poses.
        image_size: Width = height of the rendered images, pixels (HFOV 90).
        seed: Seed of the first pose's choice.
        scene_options: How a scene file is read (:class:`~gpocc_env.scenes.loaders.SceneLoadOptions` fields).
    """
    from gpocc_env.scenes import resolve_scene

    if num_poses < 1:
        raise ValueError(f"run_tour: num_poses must be >= 1, got {num_poses}")
    scene = resolve_scene(scene if scene is not None else default_scene_spec(), scene_options)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    occ = voxelize_scene(scene)
    poses = tour_poses(scene, occ, num_poses, seed)
    result = TourResult(scene_name=scene.name, out_dir=out, poses=poses, class_volumes=occ.class_volumes())
    with SceneRenderer(scene, RenderConfig(width=image_size, height=image_size)) as renderer:
        for i, pose in enumerate(poses):
            frame = renderer.render(pose, ("rgb", "depth", "labels"))
            result.images.append(_save(out / f"rgb_{i}.png", frame.rgb))
            result.images.append(_save(out / f"depth_{i}.png", colorize_depth(frame.depth)))
            result.images.append(_save(out / f"labels_{i}.png", colorize(frame.labels)))
    top = colorize(top_down_map(occ))
    for pose in poses:  # camera positions as white dots (3 x 3 voxels)
        i, j = np.floor((pose[:2, 3] - occ.grid.origin[:2]) / occ.grid.voxel_size).astype(int)
        row = occ.grid.shape[1] - 1 - j
        top[max(row - 1, 0) : row + 2, max(i - 1, 0) : i + 2] = 255
    result.images.append(_save(out / "topdown_gt.png", top, scale=4))
    return result


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gpocc-tour", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--scene", default=None, help="bundled name, 'train:3', 'seed:7' or a file (default: studio)"
    )
    parser.add_argument("--out", default="outputs/tour", help="output folder (default: outputs/tour)")
    parser.add_argument("--poses", type=int, default=4, help="number of camera poses (default: 4)")
    parser.add_argument("--size", type=int, default=256, help="image width = height in pixels (default: 256)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the pose choice (default: 0)")
    parser.add_argument(
        "--scene-options",
        default=None,
        help='JSON object of scene loader options, e.g. \'{"up_axis": "auto", "unit_scale": 0.01}\' '
        "(fields of gpocc_env.scenes.loaders.SceneLoadOptions)",
    )
    add_debug_flag(parser)
    args = parser.parse_args(argv)
    scene_options = json_object_arg(parser, "--scene-options", args.scene_options)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

    def run() -> None:
        res = run_tour(args.scene, args.out, args.poses, args.size, args.seed, scene_options)
        print(f"scene {res.scene_name!r}: {len(res.poses)} poses, {len(res.images)} images in {res.out_dir}/")
        print(format_volume_table(res.class_volumes))

    return run_cli(run, parser, args.debug)


if __name__ == "__main__":
    raise SystemExit(main())
