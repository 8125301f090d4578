"""The one check every config's ``from_dict`` makes: no unknown keys (the project's config rule)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any


def is_int(value: Any) -> bool:
    """Whether ``value`` is an int and not a bool (``True`` is an int to Python, never a size or a count here)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float and not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_known_keys(cls: type, data: Mapping[str, Any]) -> None:
    """Raise a ``ValueError`` naming the keys of ``data`` that are not fields of the dataclass ``cls``.

    The message lists the valid keys, so that a typo in a config file or a kwarg is fixed at a glance.
    """
    known = sorted(f.name for f in dataclasses.fields(cls))
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{cls.__name__}.from_dict: unknown keys {unknown}; valid keys are {known}")
