"""Benchmark: the learned mapper over one long episode, scored at several occupancy thresholds.

Walks a scene the way the main job does (the demo's forward-until-blocked walker,
``gpocc_env.agent.walker.WalkerConfig.demo``, same seed), with the ``gpocc`` mapper and its checkpoint's calibrated settings. At the chosen steps it
splats the memory once and scores every threshold (None = the paper's argmax) on the env's observed
voxels, the set ``ExploreEnv.metrics`` scores. Printed per step: the memory's size, then IoU, mIoU,
precision and recall per threshold. It measures whether the rule calibrated on 30-frame sequences
holds over a longer episode, and what limits it there.

Run: ``PYOPENGL_PLATFORM=egl .venv/bin/python benchmarks/episode_thresholds.py --scene apartment --steps 150``
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")  # before pyrender is imported (headless EGL)

import numpy as np
import torch

THRESHOLDS = "none,0.99,0.999,0.9995,0.9999,0.99999"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="apartment")
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--score-at", default="10,25,50,100,150", help="steps at which to score")
    p.add_argument("--thresholds", default=THRESHOLDS, help="occupancy thresholds; none = argmax")
    p.add_argument("--checkpoint", default=None, help="default: the bundled GPOcc++")
    p.add_argument(
        "--mapper-kwargs",
        default="{}",
        help="more mapper settings, JSON, e.g. '{\"free_space_carving\": true}'",
    )
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    import gymnasium as gym

    import gpocc_env  # noqa: F401  (registers the ids)
    from gpocc_env.agent.walker import ForwardUntilBlocked, WalkerConfig
    from gpocc_env.metrics.occupancy import OccupancyMetrics
    from perception.splatting.fields import labels_from_probabilities

    taus = [None if t.strip().lower() == "none" else float(t) for t in args.thresholds.split(",")]
    score_at = {int(s) for s in args.score_at.split(",")}
    mapper_kwargs = json.loads(args.mapper_kwargs)
    if args.checkpoint is not None:
        mapper_kwargs["checkpoint"] = args.checkpoint
    env = gym.make(
        "GPOcc/Explore-v0",
        max_episode_steps=args.steps,
        scene=args.scene,
        mapper="gpocc",
        mapper_kwargs=mapper_kwargs,
        camera={"width": 128, "height": 128},
    )
    base = env.unwrapped
    obs, _ = env.reset(seed=args.seed)
    walker = ForwardUntilBlocked(WalkerConfig.demo(), np.random.default_rng(args.seed))
    collided = False
    print(
        "| step | memory Gaussians | "
        + " | ".join(f"{t or 'argmax'}: IoU / mIoU (P / R)" for t in taus)
        + " |"
    )
    print("|" + "---|" * (2 + len(taus)))
    for step in range(1, args.steps + 1):
        obs, _, terminated, truncated, info = env.step(int(walker.act(collided, obs.get("depth"))))
        collided = info["collided"]
        if step in score_at or step == args.steps:
            probs = torch.from_numpy(base.mapper.occupancy(None))
            observed = base.episode.world.trace.observed()  # the voxels ExploreEnv.metrics scores
            cells = []
            for tau in taus:
                m = OccupancyMetrics()
                labels = labels_from_probabilities(probs, tau).to(torch.uint8).numpy()
                m.update(labels, base.ground_truth.labels, observed)
                tp, fp, fn = m.binary_counts()
                cells.append(
                    f"{100 * m.iou():.1f} / {100 * m.miou():.1f} "
                    f"({100 * tp / max(tp + fp, 1):.0f} / {100 * tp / max(tp + fn, 1):.0f})"
                )
            print(f"| {step} | {len(base.mapper.memory)} | " + " | ".join(cells) + " |", flush=True)
        if terminated or truncated:
            break
    env.close()


if __name__ == "__main__":
    main()
