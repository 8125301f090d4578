"""gpocc-env: a Gymnasium environment for embodied exploration with learned 3D occupancy perception."""

from __future__ import annotations

__version__ = "0.1.0"

# Importing gpocc_env registers the env ids (GPOcc/Explore-v0, ...); this imports gymnasium only.
from gpocc_env.envs.registration import register_envs as _register_envs

_register_envs()
