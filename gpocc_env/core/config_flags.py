"""Command-line flags generated from a config dataclass's fields, and the config built back from them.

The project's rule (``docs/architecture.md``, section 3): a config field is set on a command line by
the flag of the same name, ``--warmup-steps`` for ``warmup_steps``, so that a new field is one edit.
:func:`add_config_flags` reads the fields of a :class:`~gpocc_env.core.config.StrictConfig` class:

- the help text is the field's entry in the class docstring's ``Attributes:`` section;
- the type comes from the annotation: ``int`` / ``float`` / ``str``, a ``Literal`` gives ``choices``,
  ``X | None`` takes an ``X`` (None stays the default), a ``bool`` gives ``--x / --no-x``, a
  ``tuple[X, ...]`` takes one or more values (``tuple[X, Y]`` exactly two), and a nested config or a
  ``dict`` takes a JSON object;
- the default is the field's (or the command's own, through ``defaults``).

Flags that are not config fields (input paths, ``--debug``, ``--device`` of a benchmark, ...) stay
hand-written beside them. A flag whose name used to differ from its field keeps working for one
release as a deprecated alias (``aliases``), which logs a warning naming the new flag.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import inspect
import json
import logging
import re
import typing
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from gpocc_env.core.config import StrictConfig, coerce_value, config_class, field_types

logger = logging.getLogger(__name__)

_MISSING = dataclasses.MISSING


def flag_name(field: str) -> str:
    """``--warmup-steps`` for the field ``warmup_steps``."""
    return "--" + field.replace("_", "-")


@functools.cache
def field_help(cls: type) -> dict[str, str]:
    """Each field's entry in the ``Attributes:`` sections of ``cls``'s docstring and its bases'
    (a subclass's entry wins), joined on one line, Sphinx roles and literals as plain text."""
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or "__doc__" not in vars(klass):
            continue
        out.update(_doc_attributes(klass.__doc__ or "", names))
    return {k: re.sub(r"(?::\w+:`~?|``)([^`]*)`{1,2}", r"\1", v) for k, v in out.items()}


def _doc_attributes(doc: str, names: set[str]) -> dict[str, str]:
    """The ``name: text`` entries of the ``Attributes:`` section of a Google-style docstring."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, str] = {}
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes:")
    except StopIteration:
        return out
    entry = re.compile(r"^\s*(\w+)(?: \([^)]*\))?:\s*(.*)$")
    current: str | None = None
    for line in lines[start + 1 :]:
        if not line.strip():
            continue
        match = entry.match(line)
        if match and match.group(1) in names:
            current = match.group(1)
            out[current] = match.group(2).strip()
        elif re.match(r"^\S.*:$", line):  # the next section (Raises:, Examples:, ...)
            break
        elif current is not None:
            out[current] += " " + line.strip()
    return out


def _field_default(field: dataclasses.Field) -> Any:
    if field.default is not _MISSING:
        return field.default
    if field.default_factory is not _MISSING:
        return field.default_factory()
    return _MISSING


def _strip_none(hint: Any) -> tuple[Any, bool]:
    """``(X, True)`` for ``X | None``, else ``(hint, False)``."""
    args = typing.get_args(hint)
    if type(None) in args and typing.get_origin(hint) is not Literal:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return rest[0], True
    return hint, False


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"not valid JSON ({exc.msg} at character {exc.pos}): {text!r}"
        ) from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object ({{...}}), got {type(value).__name__}")
    return value


def _scalar_kwargs(hint: Any, name: str, cls: type) -> dict[str, Any]:
    """argparse ``type`` / ``choices`` for one value of type ``hint``."""
    if typing.get_origin(hint) is Literal:
        choices = typing.get_args(hint)
        return {"type": type(choices[0]), "choices": list(choices)}
    if hint in (int, float, str):
        return {"type": hint}
    raise TypeError(
        f"add_config_flags: {cls.__name__}.{name} has type {hint!r}, which no generated flag takes; "
        "exclude it and write its flag by hand"
    )


def _argument_kwargs(cls: type, field: dataclasses.Field, hint: Any) -> dict[str, Any]:
    """How argparse reads the field (``action``, ``type``, ``nargs``, ``choices``, ``metavar``)."""
    inner, _ = _strip_none(hint)
    if inner is bool:
        return {"action": argparse.BooleanOptionalAction}
    if config_class(inner) is not None or inner is dict or typing.get_origin(inner) in (dict, Mapping):
        return {"type": _json_object, "metavar": "JSON"}
    if inner is tuple or typing.get_origin(inner) is tuple:
        args = typing.get_args(inner)
        if len(args) == 2 and args[1] is Ellipsis:
            return {"nargs": "+", **_scalar_kwargs(args[0], field.name, cls)}
        if args and all(a == args[0] for a in args):
            return {"nargs": len(args), **_scalar_kwargs(args[0], field.name, cls)}
        raise TypeError(f"add_config_flags: {cls.__name__}.{field.name}: a mixed tuple {inner!r} has no flag")
    return _scalar_kwargs(inner, field.name, cls)


def warn_deprecated_flag(prog: str, old: str, new: str) -> None:
    """Log that the flag ``old`` of the command ``prog`` is deprecated in favour of ``new``."""
    logger.warning(
        "%s: %s is deprecated and goes in the next release; use %s (the config field's name)", prog, old, new
    )


class _StoreField(argparse._StoreAction):
    """Stores a field's value; given under one of its ``deprecated`` old names, also logs a warning."""

    def __init__(self, option_strings: list[str], dest: str, deprecated: Sequence[str] = (), **kwargs: Any):
        self.deprecated = tuple(deprecated)
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string in self.deprecated:
            warn_deprecated_flag(parser.prog, option_string, self.option_strings[0])
        super().__call__(parser, namespace, values, option_string)


class _DeprecatedSwitch(argparse.Action):
    """The old name of a bool field's flag (``--deterministic``): sets a value and logs a warning."""

    def __init__(self, option_strings: list[str], dest: str, new_flag: str, const: Any = None, **kwargs: Any):
        self.new_flag = new_flag
        super().__init__(option_strings, dest, nargs=0, const=const, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        warn_deprecated_flag(parser.prog, str(option_string), self.new_flag)
        setattr(namespace, self.dest, self.const)


def add_config_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type[StrictConfig],
    *,
    only: Sequence[str] | None = None,
    exclude: Sequence[str] = (),
    defaults: Mapping[str, Any] | None = None,
    aliases: Mapping[str, str | tuple[str, Any]] | None = None,
    help_overrides: Mapping[str, str] | None = None,
    overrides_only: bool = False,
) -> list[str]:
    """Add one flag per field of ``cls`` (see the module docstring); returns the fields added.

    Args:
        parser: The parser or argument group.
        cls: The config class.
        only: Add just these fields (in this order); None: every field not in ``exclude``.
        exclude: Fields with a hand-written flag, or none at all.
        defaults: The command's defaults where they differ from the field's (a field without a
            default and without an entry here is a required flag).
        aliases: Deprecated old flag -> field (``{"--warmup": "warmup_steps"}``); an old flag of a
            bool field that starts with ``--no-`` sets it False, any other sets it True, unless the
            entry is ``(field, value)``, the value the old flag sets.
        help_overrides: Help text where the docstring's does not suit a command line.
        overrides_only: The flags change a config read from elsewhere (a ``--config`` file): a flag
            not given is absent from the parsed namespace (see :func:`flag_values`) instead of
            taking the field's default.
    """
    defaults = dict(defaults or {})
    hints = field_types(cls)
    docs = field_help(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    names = list(only) if only is not None else [n for n in fields if n not in exclude]
    targets = {old: (t, None) if isinstance(t, str) else (t[0], t[1]) for old, t in (aliases or {}).items()}
    unknown = [n for n in (*names, *defaults, *(t for t, _ in targets.values())) if n not in fields]
    if unknown:
        raise ValueError(f"add_config_flags: {cls.__name__} has no fields {unknown}")
    old_names: dict[str, list[str]] = {}
    for old, (name, _) in targets.items():
        old_names.setdefault(name, []).append(old)
    for name in names:
        field = fields[name]
        kwargs = _argument_kwargs(cls, field, hints.get(name))
        default = defaults[name] if name in defaults else _field_default(field)
        text = (help_overrides or {}).get(name, docs.get(name, ""))
        switch = kwargs.get("action") is argparse.BooleanOptionalAction
        if overrides_only:
            kwargs["default"] = argparse.SUPPRESS
        elif default is _MISSING:
            kwargs["required"] = True
        else:
            kwargs["default"] = default
        if default is not _MISSING and not switch:  # BooleanOptionalAction adds its own
            text = f"{text} (default: {_show(default)})" if text else f"default: {_show(default)}"
        flags = [flag_name(name)]
        if not switch:  # old names of a value flag are more option strings of the same action
            flags += old_names.pop(name, [])
            kwargs.update(action=_StoreField, deprecated=flags[1:])
            if len(flags) > 1:
                text += f" (old name{'s' if len(flags) > 2 else ''} {', '.join(flags[1:])}: deprecated)"
        parser.add_argument(*flags, dest=name, help=text.replace("%", "%%"), **kwargs)
    for old, (name, value) in targets.items():
        if old not in old_names.get(name, []):
            continue
        if (
            _argument_kwargs(cls, fields[name], hints.get(name)).get("action")
            is not argparse.BooleanOptionalAction
        ):
            raise ValueError(
                f"add_config_flags: the old flag {old} names {name}, which has no generated flag"
            )
        parser.add_argument(
            old,
            dest=name,
            action=_DeprecatedSwitch,
            new_flag=flag_name(name),
            const=not old.startswith("--no-") if value is None else value,
            default=argparse.SUPPRESS,
            help=argparse.SUPPRESS,
        )
    return names


def _show(value: Any) -> str:
    if isinstance(value, tuple | list):
        return " ".join(str(v) for v in value)
    if isinstance(value, StrictConfig):
        return "the defaults"
    return str(value)


def flag_values(cls: type[StrictConfig], args: argparse.Namespace, fields: Sequence[str]) -> dict[str, Any]:
    """The values of the generated flags ``fields`` in ``args``, as the config's field types want them
    (lists as tuples, a JSON object of a nested config through its ``from_dict``); a flag absent from
    ``args`` (not given, with ``overrides_only``) is left out."""
    hints = field_types(cls)
    return {
        name: coerce_value(hints.get(name), getattr(args, name)) for name in fields if hasattr(args, name)
    }


def config_from_flags(
    cls: type[StrictConfig], args: argparse.Namespace, fields: Sequence[str], **extra: Any
) -> Any:
    """``cls`` built from the generated flags ``fields`` in ``args`` plus the fields in ``extra``."""
    return cls(**{**flag_values(cls, args, fields), **extra})
