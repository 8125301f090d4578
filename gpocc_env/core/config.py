"""The one config base of the project: :class:`StrictConfig`, and the number checks configs share.

Every configuration is a frozen dataclass that derives from :class:`StrictConfig` and checks its
values in ``__post_init__`` (see ``docs/architecture.md``, section 3). ``from_dict`` builds it from a
plain mapping (a JSON file, a checkpoint's stored dict, ``gymnasium.make`` kwargs):

- an unknown key is an error naming the class, the key, the closest valid key and every valid key,
  so that a typo is fixed at a glance;
- a nested config (a field whose type is a :class:`StrictConfig`, or ``X | None`` of one) accepts an
  instance or a mapping, which goes through the nested class's own ``from_dict``;
- a list given for a ``tuple`` field becomes a tuple (JSON has no tuples), element by element for
  nested tuple types.

The command-line flags of a config are generated from the same fields by
:mod:`gpocc_env.core.config_flags`.
"""

from __future__ import annotations

import dataclasses
import difflib
import sys
import typing
from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

T = TypeVar("T", bound="StrictConfig")


def is_int(value: Any) -> bool:
    """Whether ``value`` is an int and not a bool (``True`` is an int to Python, never a size or a count here)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float and not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


class StrictConfig:
    """Base of every frozen dataclass config: strict ``from_dict``, ``to_dict`` and ``replace``.

    A subclass is declared ``@dataclass(frozen=True)`` and documents its fields in an
    ``Attributes:`` section of its docstring (the help text of its generated CLI flags).
    """

    # What @dataclass gives every subclass: declared so that type checkers accept the dataclasses
    # functions on configs (``fields``, ``asdict``, ``replace``) without a cast.
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    @classmethod
    def from_dict(cls: type[T], data: Mapping[str, Any] | T | None) -> T:
        """Build from a mapping (None: the defaults; an instance is returned as it is).

        Raises:
            TypeError: ``data`` is neither a mapping, an instance nor None.
            ValueError: a key of ``data`` is not a field (see :meth:`check_keys`), or a value fails
                the class's checks.
        """
        if data is None:
            return cls()
        if isinstance(data, cls):
            return data
        if not isinstance(data, Mapping):
            raise TypeError(
                f"{cls.__name__}: expected a mapping or a {cls.__name__}, got {type(data).__name__}"
            )
        cls.check_keys(data)
        hints = field_types(cls)
        return cls(**{key: coerce_value(hints.get(key), value) for key, value in data.items()})

    @classmethod
    def check_keys(cls, data: Mapping[str, Any], what: str = "from_dict") -> None:
        """Raise a ``ValueError`` naming the keys of ``data`` that are not init fields of ``cls``.

        The message names the class, each unknown key with the closest valid key (the likely fix)
        and the list of valid keys.

        Args:
            data: The mapping to check.
            what: What is being built, for the message (``"from_dict"``, ``"mapper_kwargs"``, ...).
        """
        known = sorted(f.name for f in dataclasses.fields(cls) if f.init)
        unknown = sorted(set(data) - set(known))
        if not unknown:
            return
        hints = []
        for key in unknown:
            close = difflib.get_close_matches(str(key), known, n=1)
            if close:
                hints.append(f"{key!r} -> {close[0]!r}")
        fix = f" (did you mean {', '.join(hints)}?)" if hints else ""
        raise ValueError(f"{cls.__name__}.{what}: unknown keys {unknown}{fix}; valid keys are {known}")

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (nested configs as dicts)."""
        return dataclasses.asdict(self)

    def replace(self: T, **changes: Any) -> T:
        """A copy with ``changes`` applied (checked again by ``__post_init__``)."""
        return dataclasses.replace(self, **changes)


def field_types(cls: type) -> dict[str, Any]:
    """The resolved annotation of each field of the dataclass ``cls`` (a field whose annotation cannot
    be resolved, e.g. a name imported only for type checking, is left out)."""
    try:
        return typing.get_type_hints(cls)
    except Exception:
        pass
    out: dict[str, Any] = {}
    for klass in reversed(cls.__mro__):
        module = sys.modules.get(klass.__module__)
        namespace = dict(vars(module)) if module is not None else {}
        for name, annotation in vars(klass).get("__annotations__", {}).items():
            try:
                out[name] = eval(annotation, namespace) if isinstance(annotation, str) else annotation
            except Exception:
                out.pop(name, None)
    return out


def config_class(hint: Any) -> type[StrictConfig] | None:
    """The :class:`StrictConfig` class in a type hint (``X`` or ``X | None``), else None."""
    if isinstance(hint, type) and issubclass(hint, StrictConfig):
        return hint
    for arg in typing.get_args(hint):
        if isinstance(arg, type) and issubclass(arg, StrictConfig):
            return arg
    return None


def tuple_type(hint: Any) -> Any | None:
    """The ``tuple[...]`` type in a hint (``tuple[...]`` or ``tuple[...] | None``), else None."""
    if hint is tuple or typing.get_origin(hint) is tuple:
        return hint
    for arg in typing.get_args(hint):
        if arg is tuple or typing.get_origin(arg) is tuple:
            return arg
    return None


def coerce_value(hint: Any, value: Any) -> Any:
    """``value`` as the field type ``hint`` wants it: a mapping for a nested config through its
    ``from_dict``, a list for a tuple field as a tuple (recursively); anything else unchanged."""
    if hint is None:
        return value
    if isinstance(value, Mapping):
        sub = config_class(hint)
        return sub.from_dict(value) if sub is not None else value
    if isinstance(value, list | tuple):
        tup = tuple_type(hint)
        if tup is None:
            return value
        args = typing.get_args(tup)
        if not args:
            return tuple(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce_value(args[0], v) for v in value)
        if len(args) == len(value):
            return tuple(coerce_value(a, v) for a, v in zip(args, value, strict=True))
        return tuple(value)
    return value
