"""The demo's ``--drive`` job: one route through a held-out street scene with the six surround cameras.

``python -m gpocc_env.cli.demo --drive`` drives ``GPOcc/DriveLaneFollow-v0`` (the lane follower
steers; :meth:`~gpocc_env.envs.drive.env.DriveEnv.expert_action` keeps a gap to the traffic ahead)
through a val street scene with the oracle mapper (``--mapper backprojection`` for the depth-only
baseline), prints the route progress and the mapper's IoU / mIoU on the ego grid, and writes to
``--out``:

- ``drive.gif``: per step, the six views in two rows (front-left, front, front-right / back-left,
  back, back-right), the mapper's BEV map and the ground truth's (ego-centred, forward up);
- ``bev.png``: the street map (top class of every column of the static ground truth) with the route
  and the driven path, and the last step's BEV maps of the mapper and the ground truth;
- ``drive_summary.json``: the final figures.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gpocc_env.mappers.registry import mapper_names

DRIVE_MAPPERS: tuple[str, ...] = mapper_names("street")


def run_drive(args: argparse.Namespace) -> int:
    """The drive, the printed figures and the pictures (``args`` from :func:`gpocc_env.cli.demo.parse_args`)."""
    import gymnasium as gym
    from tqdm import tqdm

    import gpocc_env  # noqa: F401  (registers the ids)
    from gpocc_env.core.classes import OUTDOOR_NUM_CLASSES
    from gpocc_env.metrics.occupancy import OccupancyMetrics

    mapper = args.mapper.lower()
    if mapper not in DRIVE_MAPPERS:
        raise ValueError(
            f"--drive: --mapper must be one of {list(DRIVE_MAPPERS)} ('gpocc': the shipped street checkpoint), "
            f"got {args.mapper!r}"
        )
    split, index = _scene_arg(args.scene)
    env = gym.make(
        "GPOcc/DriveLaneFollow-v0",
        render_mode="rgb_array",
        max_episode_steps=args.steps,
        split=split,
        scene_index=index,
        mapper=mapper,
    )
    base = env.unwrapped
    t0 = time.perf_counter()
    _, info = env.reset(seed=args.seed)
    frames = [env.render()] if args.gif_every else []
    path = [(base._ego.x, base._ego.y)]
    total = OccupancyMetrics(num_classes=OUTDOOR_NUM_CLASSES)
    bar = tqdm(range(1, args.steps + 1), desc=f"driving {info['scene']}", unit="step")
    for step in bar:
        _, _, terminated, truncated, info = env.step(base.expert_action())
        path.append((base._ego.x, base._ego.y))
        total.update(base.prediction(), base.ground_truth())
        if args.gif_every and step % args.gif_every == 0:
            frames.append(env.render())
        bar.set_postfix(progress=f"{info['route_completion']:.0%}", iou=f"{info['iou']:.0%}")
        if terminated or truncated:
            break
    elapsed = time.perf_counter() - t0
    summary = {
        "scene": info["scene"],
        "mapper": mapper,
        "steps": step,
        "route_progress_m": round(info["route_progress_m"], 2),
        "route_completion": round(info["route_completion"], 4),
        "success": info["success"],
        "collision": info["collision"],
        "iou": round(100 * total.iou(), 2),
        "miou": round(100 * total.miou(), 2),
        "seconds": round(elapsed, 2),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    _plot_bev(base, np.array(path), args.out / "bev.png")
    env.close()
    print(
        f"scene {summary['scene']}: {summary['steps']} steps in {elapsed:.1f} s, drove {summary['route_progress_m']:.1f} m "
        f"({summary['route_completion']:.0%} of the route), collision: {summary['collision']}"
    )
    print(
        f"mapper {mapper}: IoU {summary['iou']:.1f}%, mIoU {summary['miou']:.1f}% on the ego grid "
        "(every voxel, all steps together)"
    )
    (args.out / "drive_summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {args.out / 'bev.png'}, {args.out / 'drive_summary.json'}", end="")
    if frames:
        from gpocc_env.render.animation import write_gif

        write_gif(frames, args.out / "drive.gif", fps=2.0 / args.gif_every)  # a step is 0.5 s
        print(f", {args.out / 'drive.gif'}", end="")
    print()
    return 0


def _scene_arg(scene: str | None) -> tuple[str, int]:
    """``"split:index"`` -> (split, index); the default is ``val:0`` (a held-out street scene)."""
    if scene is None:
        return "val", 0
    split, _, index = scene.partition(":")
    if not index.isdigit():
        raise ValueError(
            f"--drive: --scene must be 'split:index' of a street scene (e.g. val:3), got {scene!r}"
        )
    return split, int(index)


def _plot_bev(env: object, path: np.ndarray, out: Path) -> None:  # path: [N, 2] world xy of the ego
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gpocc_env.core.classes import colorize_outdoor
    from gpocc_env.envs.drive.views import bev_from_labels

    loaded = env._loaded  # type: ignore[attr-defined]
    grid = loaded.grid
    street = colorize_outdoor(bev_from_labels(loaded.labels)).transpose(1, 0, 2)  # rows = y
    x0, y0 = grid.origin[:2]
    x1, y1 = x0 + grid.extent[0], y0 + grid.extent[1]
    route = env._route.points  # type: ignore[attr-defined]
    fig, ax = plt.subplots(1, 3, figsize=(15, 5), gridspec_kw={"width_ratios": [1.6, 1, 1]})
    ax[0].imshow(street, origin="lower", extent=(x0, x1, y0, y1))
    ax[0].plot(route[:, 0], route[:, 1], color="tab:blue", lw=1, label="route")
    ax[0].plot(path[:, 0], path[:, 1], color="tab:red", lw=2, label="driven")
    ax[0].legend(loc="upper right")
    ax[0].set(
        title=f"{loaded.streets.name}: static ground truth, top class per column",
        xlabel="x, m",
        ylabel="y, m",
    )
    for a, labels, title in (
        (ax[1], env.prediction(), "mapper BEV, last step"),  # type: ignore[attr-defined]
        (ax[2], env.ground_truth(), "ground-truth BEV, last step"),  # type: ignore[attr-defined]
    ):
        a.imshow(colorize_outdoor(bev_from_labels(labels))[::-1, ::-1])  # forward up, left on the left
        a.set(title=title, xticks=[], yticks=[])
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
