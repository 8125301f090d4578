"""The learned streaming mapper for the env's perception protocol (GPOcc / GPOcc++ + Gaussian memory).

The names are imported lazily, so that :mod:`perception.mapping.config` can be imported (by the
checkpoint module) without the mapper.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GPOccMapper", "GPOccMapperConfig"]


def __getattr__(name: str) -> Any:
    if name == "GPOccMapper":
        from perception.mapping.gpocc_mapper import GPOccMapper

        return GPOccMapper
    if name == "GPOccMapperConfig":
        from perception.mapping.config import GPOccMapperConfig

        return GPOccMapperConfig
    raise AttributeError(f"module 'perception.mapping' has no attribute {name!r}")
