"""GPOcc and GPOcc++ (paper sec:gpocc, sec:gpoccpp): config, presets and the model."""

from __future__ import annotations

from perception.models.config import PRESETS, GPOccConfig, preset
from perception.models.gpocc import GPOccModel, GPOccOutput

__all__ = ["PRESETS", "GPOccConfig", "GPOccModel", "GPOccOutput", "preset"]
