"""gpocc-env: a Gymnasium environment for embodied exploration with learned 3D occupancy perception."""

from __future__ import annotations

__version__ = "0.1.0"
