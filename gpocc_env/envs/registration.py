"""Gymnasium registration of the env ids (run on ``import gpocc_env``; Gymnasium 1.x has no plugin entry points).

Ids carry versions; variants are kwargs (``gymnasium.make("GPOcc/Explore-v0", camera={"num_cameras": 4})``).
A variant's own settings are merged *into* the sub-config dicts given to ``make``, so
``make("GPOcc/ExploreMultiView-v0", camera={"width": 64})`` keeps its four cameras. A variant that
sets only top-level fields (another task) is registered with Gymnasium's ``register(kwargs=...)``
(:data:`KWARG_VARIANTS`); ``make`` kwargs override them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

ENTRY_POINT = "gpocc_env.envs.explore:ExploreEnv"
MAX_EPISODE_STEPS = 500

VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "GPOcc/Explore-v0": {},
    "GPOcc/ExploreMultiView-v0": {"camera": {"num_cameras": 4}},
    "GPOcc/ExploreContinuous-v0": {"motion": {"mode": "continuous"}},
}
# Variants that only set top-level ExploreConfig fields: Gymnasium's register(kwargs=) carries them.
KWARG_VARIANTS: dict[str, dict[str, Any]] = {
    "GPOcc/ExploreCoverageTarget-v0": {"task": "coverage_target"},  # gpocc_env.envs.tasks
}
ENV_IDS: tuple[str, ...] = (*VARIANTS, *KWARG_VARIANTS)

# The driving env (gpocc_env.envs.drive): its own config, variants the same way.
DRIVE_MAX_EPISODE_STEPS = 200  # 100 s at the nuScenes keyframe rate (0.5 s a step)
DRIVE_VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "GPOcc/Drive-v0": {},
    "GPOcc/DriveLaneFollow-v0": {"vehicle": {"mode": "lane_follow"}},
}
DRIVE_ENV_IDS: tuple[str, ...] = tuple(DRIVE_VARIANTS)


def merge_variant(defaults: Mapping[str, Mapping[str, Any]], kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with the variant's sub-config ``defaults`` filled in where the user did not set them."""
    out = dict(kwargs)
    for section, values in defaults.items():
        given = out.get(section)
        if given is None:
            out[section] = dict(values)
        elif isinstance(given, Mapping):
            out[section] = {**values, **given}
        # a config object given by the user is taken as it is: it says everything explicitly
    return out


def make_explore(**kwargs: Any) -> Any:
    from gpocc_env.envs.explore import ExploreEnv

    return ExploreEnv(**kwargs)


def make_explore_multiview(**kwargs: Any) -> Any:
    """``GPOcc/ExploreMultiView-v0``: four cameras at 0 / 90 / 180 / 270 deg (a 4-camera indoor rig, all frames fused each step).

    The paper's multi-view setting is the nuScenes six-camera surround rig: ``GPOcc/Drive-v0``.
    """
    return make_explore(**merge_variant(VARIANTS["GPOcc/ExploreMultiView-v0"], kwargs))


def make_explore_continuous(**kwargs: Any) -> Any:
    """``GPOcc/ExploreContinuous-v0``: ``Box(-1, 1, (2,))`` forward speed and yaw rate."""
    return make_explore(**merge_variant(VARIANTS["GPOcc/ExploreContinuous-v0"], kwargs))


def make_drive(**kwargs: Any) -> Any:
    from gpocc_env.envs.drive.env import DriveEnv

    return DriveEnv(**kwargs)


def make_drive_lane_follow(**kwargs: Any) -> Any:
    """``GPOcc/DriveLaneFollow-v0``: ``Discrete(3)`` speed commands, steering by a lane follower."""
    return make_drive(**merge_variant(DRIVE_VARIANTS["GPOcc/DriveLaneFollow-v0"], kwargs))


_ENTRY_POINTS = {
    "GPOcc/Drive-v0": "gpocc_env.envs.registration:make_drive",
    "GPOcc/DriveLaneFollow-v0": "gpocc_env.envs.registration:make_drive_lane_follow",
    "GPOcc/Explore-v0": ENTRY_POINT,
    "GPOcc/ExploreMultiView-v0": "gpocc_env.envs.registration:make_explore_multiview",
    "GPOcc/ExploreContinuous-v0": "gpocc_env.envs.registration:make_explore_continuous",
}


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` and :data:`DRIVE_ENV_IDS` (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id in VARIANTS:
        if env_id not in registry:
            register(id=env_id, entry_point=_ENTRY_POINTS[env_id], max_episode_steps=MAX_EPISODE_STEPS)
    for env_id, kwargs in KWARG_VARIANTS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS, kwargs=kwargs)
    for env_id in DRIVE_ENV_IDS:
        if env_id not in registry:
            register(id=env_id, entry_point=_ENTRY_POINTS[env_id], max_episode_steps=DRIVE_MAX_EPISODE_STEPS)
