"""The learned streaming mapper for the env's perception protocol (GPOcc / GPOcc++ + Gaussian memory)."""

from __future__ import annotations

from perception.mapping.gpocc_mapper import GPOccMapper, GPOccMapperConfig

__all__ = ["GPOccMapper", "GPOccMapperConfig"]
