"""The one config base: strict ``from_dict`` (unknown keys, nested configs, tuples) for every config class."""

from __future__ import annotations

import ast
import dataclasses
import importlib
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gpocc_env.core.config import StrictConfig

ROOT = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class _Inner(StrictConfig):
    """Attributes:
    size: A size.
    """

    size: int = 1


@dataclass(frozen=True)
class _Outer(StrictConfig):
    """Attributes:
    inner: Nested config.
    maybe: Optional nested config.
    pair: Two floats.
    many: Any number of pairs.
    """

    inner: _Inner = field(default_factory=_Inner)
    maybe: _Inner | None = None
    pair: tuple[float, float] = (0.0, 1.0)
    many: tuple[tuple[int, int], ...] = ()


def test_from_dict_builds_nested_configs_and_tuples():
    c = _Outer.from_dict(
        {"inner": {"size": 3}, "maybe": {"size": 4}, "pair": [2, 3], "many": [[1, 2], [3, 4]]}
    )
    assert c == _Outer(inner=_Inner(3), maybe=_Inner(4), pair=(2, 3), many=((1, 2), (3, 4)))
    assert isinstance(c.many[0], tuple)
    assert _Outer.from_dict(c.to_dict()) == c
    assert _Outer.from_dict(None) == _Outer() and _Outer.from_dict(c) is c
    with pytest.raises(TypeError, match="expected a mapping"):
        _Outer.from_dict([1])


def test_unknown_keys_name_the_class_the_key_and_the_fix():
    with pytest.raises(
        ValueError,
        match=r"_Outer.from_dict: unknown keys \['innr'\] \(did you mean 'innr' -> 'inner'\?\); valid keys are \['inner', 'many', 'maybe', 'pair'\]",
    ):
        _Outer.from_dict({"innr": {}})
    with pytest.raises(ValueError, match=r"_Inner.from_dict: unknown keys \['sise'\]"):
        _Outer.from_dict({"inner": {"sise": 2}})  # the nested class names itself


def _config_classes() -> list[type]:
    """Every dataclass named ``*Config`` (or with a ``from_dict``) in the library packages."""
    found = []
    for package in ("gpocc_env", "perception", "agents"):
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in tree.body:
                if not isinstance(node, ast.ClassDef):
                    continue
                is_dataclass = any("dataclass" in ast.unparse(d) for d in node.decorator_list)
                has_from_dict = any(
                    isinstance(b, ast.FunctionDef) and b.name == "from_dict" for b in node.body
                )
                if is_dataclass and (node.name.endswith("Config") or has_from_dict):
                    module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
                    found.append(getattr(importlib.import_module(module), node.name))
    return found


def test_every_config_dataclass_derives_from_the_one_base():
    classes = _config_classes()
    assert len(classes) >= 35  # the scan found them (a broken scan would pass vacuously)
    # CalibrationResult is a record of measured results with its own file format, not a config.
    not_based = [
        c.__qualname__
        for c in classes
        if not issubclass(c, StrictConfig) and c.__name__ != "CalibrationResult"
    ]
    assert not_based == []
    for cls in classes:
        if issubclass(cls, StrictConfig) and all(
            f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            for f in dataclasses.fields(cls)
            if f.init
        ):
            with pytest.raises(ValueError, match=rf"{cls.__name__}\.from_dict: unknown keys"):
                cls.from_dict({"no_such_field": 1})
