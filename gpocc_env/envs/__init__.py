"""The Gymnasium environments: ``GPOcc/Explore-v0`` and its variants.

``ExploreEnv`` is imported lazily so that ``import gpocc_env`` (which registers the ids) stays light.
"""

from __future__ import annotations

from typing import Any

from gpocc_env.envs.registration import ENV_IDS, MAX_EPISODE_STEPS, VARIANTS, register_envs

__all__ = ["ENV_IDS", "MAX_EPISODE_STEPS", "VARIANTS", "ExploreConfig", "ExploreEnv", "register_envs"]


def __getattr__(name: str) -> Any:
    if name == "ExploreEnv":
        from gpocc_env.envs.explore import ExploreEnv

        return ExploreEnv
    if name == "ExploreConfig":
        from gpocc_env.envs.config import ExploreConfig

        return ExploreConfig
    raise AttributeError(f"module 'gpocc_env.envs' has no attribute {name!r}")
