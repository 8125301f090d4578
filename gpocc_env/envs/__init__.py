"""The Gymnasium environments: ``GPOcc/Explore-v0`` and its variants, ``GPOcc/Drive-v0`` and its variant.

``ExploreEnv`` is imported lazily so that ``import gpocc_env`` (which registers the ids) stays light.
"""

from __future__ import annotations

from typing import Any

from gpocc_env.envs.registration import DRIVE_ENV_IDS, ENV_IDS, MAX_EPISODE_STEPS, VARIANTS, register_envs

__all__ = [
    "DRIVE_ENV_IDS",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "VARIANTS",
    "DriveEnv",
    "ExploreConfig",
    "ExploreEnv",
    "register_envs",
]


def __getattr__(name: str) -> Any:
    if name == "ExploreEnv":
        from gpocc_env.envs.explore import ExploreEnv

        return ExploreEnv
    if name == "DriveEnv":
        from gpocc_env.envs.drive.env import DriveEnv

        return DriveEnv
    if name == "ExploreConfig":
        from gpocc_env.envs.config import ExploreConfig

        return ExploreConfig
    raise AttributeError(f"module 'gpocc_env.envs' has no attribute {name!r}")
