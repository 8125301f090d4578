"""Command-line flags generated from config fields: names, types, help, defaults and deprecated aliases."""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass, field
from typing import Literal

import pytest

from gpocc_env.core.config import StrictConfig
from gpocc_env.core.config_flags import add_config_flags, config_from_flags, field_help, flag_values


@dataclass(frozen=True)
class _Sub(StrictConfig):
    """Attributes:
    weight: A weight.
    """

    weight: float = 1.0


@dataclass(frozen=True)
class _Run(StrictConfig):
    """A run.

    Attributes:
        out_dir: Where it goes
            (two lines).
        warmup_steps: Warm-up steps, see :class:`_Sub` and ``lr``.
        mode: ``"a"`` or ``"b"``.
        tau: A threshold or None.
        resume: Continue an earlier run.
        sizes: Image sizes.
        pair: Two values.
        sub: Nested settings.
    """

    out_dir: str
    warmup_steps: int = 100
    mode: Literal["a", "b"] = "a"
    tau: float | None = None
    resume: bool = True
    sizes: tuple[int, ...] = (64,)
    pair: tuple[float, float] = (0.0, 1.0)
    sub: _Sub = field(default_factory=_Sub)


def _parser(**kwargs) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="t")
    add_config_flags(p, _Run, **kwargs)
    return p


def test_flags_are_the_field_names_with_their_types_and_defaults():
    p = _parser()
    args = p.parse_args(["--out-dir", "o"])
    assert config_from_flags(
        _Run, args, ["out_dir", "warmup_steps", "mode", "tau", "resume", "sizes", "pair", "sub"]
    ) == _Run(out_dir="o")
    args = p.parse_args(
        ["--out-dir", "o", "--warmup-steps", "7", "--mode", "b", "--tau", "0.5", "--no-resume", "--sizes", "32", "48",
         "--pair", "2", "3", "--sub", '{"weight": 2}']
    )  # fmt: skip
    run = config_from_flags(_Run, args, list(_Run.__dataclass_fields__))
    assert run == _Run("o", 7, "b", 0.5, False, (32, 48), (2.0, 3.0), _Sub(2.0))
    with pytest.raises(SystemExit):
        p.parse_args(["--out-dir", "o", "--mode", "c"])  # Literal choices
    with pytest.raises(SystemExit):
        p.parse_args([])  # a field without a default is required
    with pytest.raises(SystemExit):
        p.parse_args(["--out-dir", "o", "--sub", "[1]"])  # a nested config takes a JSON object


def test_help_comes_from_the_attributes_section():
    docs = field_help(_Run)
    assert docs["out_dir"] == "Where it goes (two lines)."
    assert docs["warmup_steps"] == "Warm-up steps, see _Sub and lr."
    text = _parser().format_help()
    assert "Warm-up steps, see _Sub and lr. (default: 100)" in " ".join(text.split())
    assert "--resume, --no-resume" in text


def test_deprecated_aliases_set_the_field_and_warn(caplog):
    p = _parser(aliases={"--warmup": "warmup_steps", "--out": "out_dir", "--fresh": ("resume", False)})
    with caplog.at_level(logging.WARNING):
        args = p.parse_args(["--out", "o", "--warmup", "5", "--fresh"])
    assert (args.out_dir, args.warmup_steps, args.resume) == ("o", 5, False)
    messages = [r.getMessage() for r in caplog.records]
    assert (
        len(messages) == 3 and "t: --warmup is deprecated" in messages[1] and "--warmup-steps" in messages[1]
    )
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        p.parse_args(["--out-dir", "o", "--warmup-steps", "5"])
    assert caplog.records == []
    with pytest.raises(ValueError, match="has no fields"):
        _parser(aliases={"--x": "no_such_field"})


def test_overrides_only_leaves_flags_not_given_out():
    args = _parser(overrides_only=True).parse_args(["--tau", "0.2"])
    assert flag_values(_Run, args, list(_Run.__dataclass_fields__)) == {"tau": 0.2}


def test_a_type_without_a_flag_must_be_excluded():
    @dataclass(frozen=True)
    class Odd(StrictConfig):
        x: complex = 1j

    with pytest.raises(TypeError, match=r"Odd.x has type .*exclude it"):
        add_config_flags(argparse.ArgumentParser(), Odd)
    add_config_flags(argparse.ArgumentParser(), Odd, exclude=("x",))
