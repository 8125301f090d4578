"""The README's main job: one exploration episode on a bundled scene, with pictures.

``python -m gpocc_env.cli.demo`` (or ``bash scripts/demo.sh``) walks a scripted agent (forward until
blocked, then turn towards open space; the learned agents come with the agents package)
through ``GPOcc/Explore-v0`` with the shipped GPOcc++ checkpoint as the mapper (``--mapper gpocc``,
the default checkpoint of ``make_mapper("gpocc")``; ``--mapper oracle`` for the exact one), shows a progress bar,
prints the coverage and the mapper's IoU / mIoU against the ground truth, and writes to ``--out``
(``outputs/demo``):

- ``episode.gif``: the composite view (camera | mapper's semantic map | ground truth) per step;
- ``coverage.png``: explored floor ratio and area, and IoU, over the steps;
- ``summary.json``: the final figures.

``--drive`` runs the driving job instead (:mod:`gpocc_env.cli.drive_demo`: a route through a street
scene with the nuScenes six-camera rig, ``drive.gif`` and ``bev.png``).

The learned mapper keeps its occupancy field up to date from the memory's changes, so the metrics
and the picture of a step cost milliseconds: both are taken every step with either mapper (the GIF
keeps every ``--gif-every``-th frame, 1 by default). The learned mapper's episode is shorter (150
steps) because its step (the model, the memory fusion, the field) costs far more than the oracle's.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from gpocc_env.agent.walker import ForwardUntilBlocked, WalkerConfig
from gpocc_env.core.cli import add_debug_flag, run_cli

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

PROG = "python -m gpocc_env.cli.demo"


def default_scene() -> str:
    """The first bundled scene (``apartment`` when present), else a validation-split scene."""
    from gpocc_env.scenes.bundled import list_bundled_scenes

    names = list_bundled_scenes()
    if "apartment" in names:
        return "apartment"
    return names[0] if names else "val:0"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--scene", default=None, help="bundled name, scene file or 'split:index' (default: a bundled scene)"
    )
    p.add_argument(
        "--steps", type=int, default=None, help="episode length (default 150 with gpocc, else 250)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--mapper",
        default=None,
        help="'gpocc' (default: the bundled GPOcc++ checkpoint), 'oracle' or 'none'; with --drive 'oracle' "
        "(default), 'backprojection' or 'gpocc' (the street checkpoint)",
    )
    p.add_argument(
        "--drive",
        action="store_true",
        help="drive a route through a held-out street scene with the nuScenes six-camera rig instead "
        "(GPOcc/DriveLaneFollow-v0; writes drive.gif and bev.png; --scene is then 'split:index', default val:0)",
    )
    p.add_argument("--size", type=int, default=128, help="camera image side, pixels (default 128)")
    p.add_argument(
        "--cameras",
        type=int,
        default=1,
        help="cameras in the rig (4 = yaw 0/90/180/270 deg; the paper's six-camera rig is --drive)",
    )
    p.add_argument(
        "--out", type=Path, default=Path("outputs/demo"), help="output folder (default outputs/demo)"
    )
    p.add_argument(
        "--gif-every", type=int, default=1, help="keep every n-th frame in the GIF (0: no GIF; default 1)"
    )
    p.add_argument(
        "--metrics-every", type=int, default=1, help="compute IoU / mIoU every n steps (default 1)"
    )
    add_debug_flag(p)
    args = p.parse_args(argv)
    if args.mapper is None:
        args.mapper = "oracle" if args.drive else "gpocc"
    learned = args.mapper.lower() == "gpocc"
    default_steps = 120 if args.drive else (150 if learned else 250)
    args.steps = args.steps if args.steps is not None else default_steps
    if args.steps <= 0 or args.gif_every < 0 or args.metrics_every <= 0:
        p.error("--steps and --metrics-every must be positive, --gif-every >= 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.drive:
        from gpocc_env.cli.drive_demo import run_drive

        return run_cli(
            lambda: run_drive(args), argparse.ArgumentParser(prog="python -m gpocc_env.cli.demo"), args.debug
        )
    return run_cli(
        lambda: run(args), argparse.ArgumentParser(prog="python -m gpocc_env.cli.demo"), args.debug
    )


def run(args: argparse.Namespace) -> int:
    """The episode, the printed figures and the pictures of :func:`main`."""
    import gymnasium as gym
    from tqdm import tqdm

    import gpocc_env  # noqa: F401  (registers the ids)

    scene = args.scene or default_scene()
    mapper = None if args.mapper.lower() == "none" else args.mapper
    env = gym.make(
        "GPOcc/Explore-v0",
        render_mode="rgb_array",
        max_episode_steps=args.steps,
        scene=scene,
        mapper=mapper,
        camera={"width": args.size, "height": args.size, "num_cameras": args.cameras},
        # the walker turns towards the deeper half of the depth image (depth is on request only)
        observation={"keys": ("rgb", "depth", "pose", "coverage") + (("map",) if mapper else ())},
    )
    base = env.unwrapped
    t0 = time.perf_counter()
    obs, info = env.reset(seed=args.seed)
    walker = ForwardUntilBlocked(WalkerConfig.demo(), np.random.default_rng(args.seed))
    frames = [env.render()] if args.gif_every else []
    history = {
        "step": [0],
        "explored_ratio": [info["explored_ratio"]],
        "explored_m2": [info["explored_area_m2"]],
    }
    iou_hist: dict[str, list[float]] = {"step": [], "iou": [], "miou": []}
    collided = False
    bar = tqdm(range(1, args.steps + 1), desc=f"exploring {scene}", unit="step")
    for step in bar:
        obs, _, terminated, truncated, info = env.step(int(walker.act(collided, obs.get("depth"))))
        collided = info["collided"]
        history["step"].append(step)
        history["explored_ratio"].append(info["explored_ratio"])
        history["explored_m2"].append(info["explored_area_m2"])
        if mapper is not None and (step % args.metrics_every == 0 or step == args.steps):
            m = base.metrics()
            iou_hist["step"].append(step)
            iou_hist["iou"].append(m["iou"])
            iou_hist["miou"].append(m["miou"])
        if args.gif_every and step % args.gif_every == 0:
            frames.append(env.render())
        bar.set_postfix(explored=f"{info['explored_ratio']:.0%}", collisions=info["collisions"])
        if terminated or truncated:
            break
    elapsed = time.perf_counter() - t0
    summary = {
        "scene": info["scene"],
        "steps": history["step"][-1],
        "explored_area_m2": round(info["explored_area_m2"], 3),
        "explored_ratio": round(info["explored_ratio"], 4),
        "observed_volume_m3": round(info["observed_volume_m3"], 3),
        "collisions": info["collisions"],
        "seconds": round(elapsed, 2),
    }
    if mapper is not None:
        m = base.metrics()
        summary.update({k: round(float(v), 4) for k, v in m.items()})
    env.close()

    args.out.mkdir(parents=True, exist_ok=True)
    print(
        f"scene {summary['scene']}: {summary['steps']} steps in {elapsed:.1f} s, explored "
        f"{summary['explored_area_m2']:.2f} m^2 ({summary['explored_ratio']:.1%} of the floor), observed volume "
        f"{summary['observed_volume_m3']:.2f} m^3, {summary['collisions']} collisions"
    )
    if mapper is not None:
        print(
            f"mapper {mapper}: IoU {summary['iou']:.1%}, mIoU {summary['miou']:.1%} on the observed voxels; "
            f"IoU {summary['scene_iou']:.1%} on the whole scene"
        )
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(history, iou_hist, args.out / "coverage.png")
    print(f"wrote {args.out / 'coverage.png'}, {args.out / 'summary.json'}", end="")
    if frames:
        from gpocc_env.render.animation import write_gif

        write_gif(frames, args.out / "episode.gif", fps=10.0 / args.gif_every)
        print(f", {args.out / 'episode.gif'}", end="")
    print()
    return 0


def _plot(history: dict[str, list[float]], iou: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(history["step"], history["explored_ratio"], color="tab:green")
    ax[0].set(xlabel="step", ylabel="explored floor ratio", ylim=(0, 1), title="coverage")
    ratio, area = history["explored_ratio"][-1], history["explored_m2"][-1]
    if ratio > 0:  # a second scale in m^2, aligned with the ratio axis (ratio 1 = the whole floor)
        twin = ax[0].twinx()
        twin.set_ylim(0, area / ratio)
        twin.set_ylabel("explored floor, m$^2$")
    if iou["step"]:
        marker = "." if len(iou["step"]) <= 40 else None  # dots only where the points are few
        ax[1].plot(iou["step"], iou["iou"], label="IoU", marker=marker)
        ax[1].plot(iou["step"], iou["miou"], label="mIoU", marker=marker)
        ax[1].legend()
    ax[1].set(xlabel="step", ylabel="on observed voxels", ylim=(0, 1), title="mapper vs ground truth")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
