"""The mapper registry: the one place that names the mappers the envs can build, and ``make_mapper``.

Built-in mappers are listed in :data:`BUILTIN_MAPPERS`, by the env family they map for
(``"indoor"``: ``GPOcc/Explore-*``; ``"street"``: ``GPOcc/Drive-*``). Other packages add theirs
without this package naming them, through the Python entry-point group of the family
(:data:`ENTRY_POINT_GROUPS`; the perception package registers ``"gpocc"`` there in its
``pyproject.toml``) or at run time with :func:`register_mapper`. A factory is looked up by name at
the first ``make_mapper`` of that name, and imported only then (torch stays unimported for the
oracle).
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from importlib import metadata
from typing import Any, Literal

from gpocc_env.core import forks  # noqa: F401  (notes forks from now on: gpocc_env.core.forks)
from gpocc_env.mappers.base import MapperBase, ProtocolMapper
from gpocc_env.mappers.protocol import Mapper

MapperFamily = Literal["indoor", "street"]
MapperFactory = Callable[..., MapperBase]

# name -> "module:attribute" of the factory (a callable taking the mapper's keyword arguments).
BUILTIN_MAPPERS: dict[str, dict[str, str]] = {
    "indoor": {"oracle": "gpocc_env.mappers.oracle:make_oracle_mapper"},
    "street": {
        "oracle": "gpocc_env.mappers.surround:SurroundOracleMapper",
        "backprojection": "gpocc_env.mappers.surround:DepthBackprojectionMapper",
    },
}
ENTRY_POINT_GROUPS: dict[str, str] = {"indoor": "gpocc_env.mappers", "street": "gpocc_env.street_mappers"}

_registered: dict[str, dict[str, MapperFactory | str]] = {family: {} for family in BUILTIN_MAPPERS}


def register_mapper(name: str, factory: MapperFactory | str, family: MapperFamily = "indoor") -> None:
    """Make ``make_mapper(name)`` build mappers with ``factory`` (a callable or ``"module:attribute"``).

    Raises:
        ValueError: ``name`` is a built-in mapper's, or ``family`` is unknown.
    """
    if family not in BUILTIN_MAPPERS:
        raise ValueError(f"register_mapper: unknown family {family!r}; choose one of {list(BUILTIN_MAPPERS)}")
    if name in BUILTIN_MAPPERS[family]:
        raise ValueError(f"register_mapper: {name!r} is a built-in {family} mapper")
    _registered[family][name] = factory


@functools.cache
def _entry_points(family: str) -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUPS[family])}


def mapper_names(family: MapperFamily = "indoor") -> tuple[str, ...]:
    """The names ``make_mapper`` knows for ``family``: built-in, registered and installed (entry points)."""
    names = {*BUILTIN_MAPPERS[family], *_registered[family], *_entry_points(family)}
    return tuple(sorted(names))


def _factory(name: str, family: str) -> MapperFactory:
    target: MapperFactory | str | None = BUILTIN_MAPPERS[family].get(name) or _registered[family].get(name)
    ep = _entry_points(family).get(name) if target is None else None
    if ep is not None:
        target = ep.value
    if target is None:
        raise ValueError(
            f"make_mapper: unknown mapper {name!r}; choose one of {list(mapper_names(family))}, None, or pass an "
            "object with reset / update / occupancy / observed / close (gpocc_env.mappers.MapperBase); "
            f"installed packages add mappers through the entry-point group {ENTRY_POINT_GROUPS[family]!r} "
            "(after a change of pyproject.toml, reinstall: bash scripts/setup.sh)"
        )
    if callable(target):
        return target
    module, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ImportError as err:
        raise ImportError(
            f"make_mapper({name!r}): its factory {target} could not be imported: {err}"
        ) from err


def make_mapper(
    spec: str | MapperBase | Mapper | None, family: MapperFamily = "indoor", **kwargs: Any
) -> MapperBase | None:
    """Build a mapper.

    Args:
        spec: A name of :func:`mapper_names` (``"oracle"``: :class:`~gpocc_env.mappers.oracle.OracleMapper`;
            ``"gpocc"``: the learned GPOcc++ mapper, whose factory the perception package registers:
            kwargs ``checkpoint`` (default: the bundled one) and what its ``from_checkpoint`` accepts,
            the checkpoint read at first use in the process that uses it), a :class:`MapperBase`
            (returned as is), another object with the five protocol methods (wrapped in
            :class:`~gpocc_env.mappers.base.ProtocolMapper`), or None (no perception: the env then
            offers no ``map`` / ``occupancy`` observation).
        family: Which env family the name is looked up for (``"indoor"`` or ``"street"``).
        **kwargs: Keyword arguments of the named mapper's factory.

    Raises:
        ValueError: Unknown name, unknown or invalid kwargs of the named mapper (the message lists the
            valid ones), or kwargs given with an instance / None.
        FileNotFoundError: A checkpoint that does not exist (``"gpocc"``).
        ImportError: The named mapper's factory cannot be imported (``"gpocc"`` without torch).
    """
    if spec is None or not isinstance(spec, str):
        if kwargs:
            raise ValueError(
                f"make_mapper: keyword arguments {sorted(kwargs)} need a mapper name, got {spec!r}"
            )
        if spec is None or isinstance(spec, MapperBase):
            return spec
        if isinstance(spec, Mapper):
            return ProtocolMapper(spec)
        raise ValueError(
            f"make_mapper: {spec!r} does not implement the mapper protocol (gpocc_env.mappers.Mapper)"
        )
    return _factory(spec, family)(**kwargs)
