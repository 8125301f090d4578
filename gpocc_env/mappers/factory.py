"""``make_mapper``: the perception modules the env can drive, by name."""

from __future__ import annotations

import dataclasses
import os
import sys
from typing import Any, Literal

from gpocc_env.mappers.oracle import OracleMapper
from gpocc_env.mappers.protocol import Mapper
from gpocc_env.mappers.raycast import RayCastConfig

MapperName = Literal["oracle", "gpocc"]
MAPPER_NAMES: tuple[str, ...] = ("oracle", "gpocc")

_forked_after_torch = False  # this process was forked from one that had imported torch


def _note_fork() -> None:
    global _forked_after_torch
    _forked_after_torch = _forked_after_torch or "torch" in sys.modules


# Registered here, not where torch is used: this module is imported with gpocc_env, before any fork.
os.register_at_fork(after_in_child=_note_fork)


def forked_after_torch() -> bool:
    """Whether this process was forked from one that had imported torch.

    Torch's OpenMP thread pool, once used in the parent, deadlocks in a forked child's first
    multi-threaded kernel; :mod:`gpocc_env.mappers.lazy_gpocc` uses one thread in such a process.
    """
    return _forked_after_torch


def make_mapper(spec: MapperName | Mapper | None, **kwargs: Any) -> Mapper | None:
    """Build a mapper.

    Args:
        spec: ``"oracle"`` (:class:`OracleMapper`, kwargs go to it), ``"gpocc"`` (the learned GPOcc++
            mapper of the perception package; kwargs: ``checkpoint`` path (default: the bundled
            ``assets/checkpoints/gpocc_pp_rgbd.pt``, GPOcc++ on the rendered depth), then whatever its
            ``from_checkpoint`` accepts; the checkpoint's calibrated settings, such as its occupancy
            threshold, are the defaults; the arguments are checked here, the checkpoint is read at
            first use, in the process that uses it: :class:`~gpocc_env.mappers.lazy_gpocc.LazyGPOccMapper`),
            an object implementing :class:`Mapper` (returned as is), or
            None (no perception: the env then offers no ``map`` / ``occupancy`` observation).
        **kwargs: Constructor arguments of the named mapper.

    Raises:
        ValueError: Unknown name, unknown or invalid kwargs of the named mapper (the message lists the
            valid ones), or kwargs given with an instance / None.
        FileNotFoundError: ``"gpocc"`` with a checkpoint that does not exist.
        ImportError: ``"gpocc"`` while the perception package (or torch) cannot be imported.
    """
    if spec is None or (not isinstance(spec, str) and isinstance(spec, Mapper)):
        if kwargs:
            raise ValueError(
                f"make_mapper: keyword arguments {sorted(kwargs)} need a mapper name, got {spec!r}"
            )
        return spec
    if spec == "oracle":
        return _make_oracle(**kwargs)
    if spec == "gpocc":
        return _make_gpocc(**kwargs)
    raise ValueError(
        f"make_mapper: unknown mapper {spec!r}; choose one of {list(MAPPER_NAMES)}, None, or pass an object "
        "with reset / update / occupancy / observed / close (gpocc_env.mappers.Mapper)"
    )


def _make_oracle(**kwargs: Any) -> Mapper:
    raycast = sorted(f.name for f in dataclasses.fields(RayCastConfig))
    unknown = sorted(set(kwargs) - {"config", "label_source", *raycast})
    if unknown:
        raise ValueError(
            f"mapper='oracle': unknown mapper_kwargs {unknown}; valid keys are "
            f"{['config', 'label_source', *raycast]} (RayCastConfig fields: {raycast})"
        )
    try:
        return OracleMapper(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"mapper='oracle': invalid mapper_kwargs ({exc})") from exc


def _make_gpocc(checkpoint: str | None = None, **kwargs: Any) -> Mapper:
    if checkpoint is None:  # GPOcc++ on the rendered depth, shipped in assets/ (README, "Measured figures")
        from assets import asset_path

        checkpoint = str(asset_path("checkpoints", "gpocc_pp_rgbd.pt"))
    try:
        import perception.mapping.gpocc_mapper  # noqa: F401  (lazy_gpocc, once imported, would hide a failure)
        from gpocc_env.mappers.lazy_gpocc import LazyGPOccMapper
    except ImportError as err:  # the perception package is optional for env users
        raise ImportError(
            "make_mapper('gpocc') needs perception.mapping.gpocc_mapper.GPOccMapper (the perception package and "
            f"torch); importing it failed: {err}"
        ) from err
    return LazyGPOccMapper(checkpoint, **kwargs)
