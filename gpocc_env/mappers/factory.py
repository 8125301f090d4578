"""``make_mapper``: the perception modules the env can drive, by name."""

from __future__ import annotations

from typing import Any, Literal

from gpocc_env.mappers.oracle import OracleMapper
from gpocc_env.mappers.protocol import Mapper

MapperName = Literal["oracle", "gpocc"]
MAPPER_NAMES: tuple[str, ...] = ("oracle", "gpocc")


def make_mapper(spec: MapperName | Mapper | None, **kwargs: Any) -> Mapper | None:
    """Build a mapper.

    Args:
        spec: ``"oracle"`` (:class:`OracleMapper`, kwargs go to it), ``"gpocc"`` (the learned GPOcc++
            mapper of the perception package; kwargs: ``checkpoint`` path (default: the bundled
            ``assets/checkpoints/gpocc_pp.pt``), then whatever its
            ``from_checkpoint`` accepts; the checkpoint's calibrated settings, such as its occupancy
            threshold, are the defaults), an object implementing :class:`Mapper` (returned as is), or
            None (no perception: the env then offers no ``map`` / ``occupancy`` observation).
        **kwargs: Constructor arguments of the named mapper.

    Raises:
        ValueError: Unknown name, or kwargs given with an instance / None.
        ImportError: ``"gpocc"`` while the perception package (or torch) cannot be imported.
    """
    if spec is None or (not isinstance(spec, str) and isinstance(spec, Mapper)):
        if kwargs:
            raise ValueError(
                f"make_mapper: keyword arguments {sorted(kwargs)} need a mapper name, got {spec!r}"
            )
        return spec
    if spec == "oracle":
        return OracleMapper(**kwargs)
    if spec == "gpocc":
        return _make_gpocc(**kwargs)
    raise ValueError(
        f"make_mapper: unknown mapper {spec!r}; choose one of {list(MAPPER_NAMES)}, None, or pass an object "
        "with reset / update / occupancy / observed / close (gpocc_env.mappers.Mapper)"
    )


def _make_gpocc(checkpoint: str | None = None, **kwargs: Any) -> Mapper:
    if checkpoint is None:  # the GPOcc++ checkpoint shipped in assets/ (README, "Measured figures")
        from assets import asset_path

        checkpoint = str(asset_path("checkpoints", "gpocc_pp.pt"))
    try:
        from perception.mapping.gpocc_mapper import GPOccMapper
    except ImportError as err:  # the perception package is optional for env users
        raise ImportError(
            "make_mapper('gpocc') needs perception.mapping.gpocc_mapper.GPOccMapper (the perception package and "
            f"torch); importing it failed: {err}"
        ) from err
    return GPOccMapper.from_checkpoint(checkpoint, **kwargs)
