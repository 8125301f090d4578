"""The learned mapper as the env builds it (``make_mapper("gpocc")``): the checkpoint is read in the process that first uses it.

:func:`make_gpocc_mapper` is the factory this package registers for the name ``"gpocc"`` in the
entry-point group ``gpocc_env.mappers`` (``pyproject.toml``; :mod:`gpocc_env.mappers.registry`).


``make_mapper("gpocc")`` runs in ``ExploreEnv.__init__``, which Gymnasium's ``AsyncVectorEnv`` calls
once in the parent (a throw-away env for the spaces) and once in every worker. Building the model
there would run torch kernels in the parent with its thread pool; workers forked afterwards then
deadlock in their first multi-threaded kernel (the GNU OpenMP runtime torch uses is not fork-safe).
:class:`LazyGPOccMapper` therefore only checks its arguments on construction and reads the
checkpoint at its first use (the env's first ``reset``), in the process that steps the env.

The env's stream is denser than the evaluation protocols' (a step moves the camera 0.25 m or turns it
30 deg; the protocols give the mapper every 6th frame of a walk), so the mapper the env builds
integrates keyframes (:data:`ENV_KEYFRAMES`: a step whose camera moved >= 0.3 m or turned >= 45 deg
since the last integrated step; :mod:`perception.mapping.gpocc_mapper`), about every second step of
the frontier agent. Measured with ``benchmarks/bench_gpocc_mapper.py`` (500 frontier steps, 4 scenes):
the env steps about twice as fast and the embodied IoU at the end is no lower than integrating every
step (``benchmarks/results/mapper_loop.md``). ``mapper_kwargs={"keyframe_translation": 0,
"keyframe_rotation_deg": 0}`` integrates every step, ``mapper_kwargs={"keyframe_every": k}``
every ``k``-th step (the schedule that lets vector-env workers integrate on the same steps).

A process forked from one that had imported torch may inherit a used OpenMP pool; before building
the model there, torch is set to one thread (as PyTorch's own DataLoader workers are), which
avoids the deadlock whatever the parent ran.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import torch

from gpocc_env.core.forks import forked_after_torch
from perception.default_checkpoint import default_checkpoint
from perception.mapping.config import GPOccMapperConfig
from perception.mapping.gpocc_mapper import GPOccMapper

logger = logging.getLogger(__name__)

# the keyframe rule of the env's learned mapper (module docstring); mapper_kwargs override it
ENV_KEYFRAMES: dict[str, float] = {"keyframe_translation": 0.3, "keyframe_rotation_deg": 45.0}


def use_one_thread_if_forked() -> None:
    """Set torch to one thread in a process forked after torch was imported (module docstring)."""
    if forked_after_torch() and torch.get_num_threads() > 1:
        logger.info(
            "process %d was forked after torch was imported: using 1 torch thread "
            "(a forked OpenMP pool deadlocks)",
            os.getpid(),
        )
        torch.set_num_threads(1)


class LazyGPOccMapper(GPOccMapper):
    """A :class:`GPOccMapper` whose checkpoint is read at first use (see the module docstring).

    Until then it holds only its arguments; the first access to the mapper's state (``reset``,
    ``update``, ``config``, ``model``, ...) builds it with :meth:`GPOccMapper.from_checkpoint`.
    ``close`` before that builds nothing.

    Args:
        checkpoint: The checkpoint file (checked to exist here).
        **kwargs: What :meth:`GPOccMapper.from_checkpoint` accepts besides the path (checked here).

    Raises:
        FileNotFoundError: ``checkpoint`` is not a file.
        ValueError: Unknown or invalid keyword arguments.
    """

    def __init__(self, checkpoint: str | Path, **kwargs: Any) -> None:  # no super().__init__: built lazily
        check_gpocc_kwargs(kwargs)
        path = Path(checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"make_mapper('gpocc'): checkpoint {path} does not exist")
        self.__dict__["_lazy_args"] = (path, dict(kwargs))

    @property
    def built(self) -> bool:
        """Whether the model has been read (the first use happened)."""
        return "_lazy_args" not in self.__dict__

    def build(self) -> None:
        """Read the checkpoint and build the mapper now (a no-op once built)."""
        args = self.__dict__.pop("_lazy_args", None)
        if args is None:
            return
        path, kwargs = args
        use_one_thread_if_forked()
        try:
            mapper = GPOccMapper.from_checkpoint(path, **kwargs)
        except BaseException:
            self.__dict__["_lazy_args"] = args  # still unbuilt: the next use raises the same error
            raise
        for key, value in mapper.__dict__.items():
            self.__dict__.setdefault(key, value)  # attributes set on this object before the build win

    def __getattr__(self, name: str) -> Any:
        # Only reached for attributes not found normally: before the build, the mapper's state.
        if name.startswith("__") or "_lazy_args" not in self.__dict__:
            raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")
        self.build()
        return getattr(self, name)

    def close(self) -> None:
        if self.built:
            super().close()


def check_gpocc_kwargs(kwargs: dict[str, Any]) -> None:
    """Raise ValueError, naming the env argument and the valid keys, unless ``kwargs`` suit ``from_checkpoint``."""
    fields = {k: v for k, v in kwargs.items() if k not in ("device", "config")}
    valid = sorted(["checkpoint", "device", "config", *GPOccMapperConfig.__dataclass_fields__])
    unknown = sorted(set(fields) - set(GPOccMapperConfig.__dataclass_fields__))
    if unknown:
        raise ValueError(f"mapper='gpocc': unknown mapper_kwargs {unknown}; valid keys are {valid}")
    if kwargs.get("config") is not None and fields:
        raise ValueError(
            f"mapper='gpocc': mapper_kwargs give both 'config' and its fields {sorted(fields)}; pass one"
        )
    try:
        GPOccMapperConfig.from_dict(fields)
        torch.device(kwargs.get("device", "cpu"))
    except (TypeError, ValueError, RuntimeError) as exc:
        raise ValueError(f"mapper='gpocc': invalid mapper_kwargs ({exc})") from exc


def make_gpocc_mapper(checkpoint: str | Path | None = None, **kwargs: Any) -> LazyGPOccMapper:
    """``make_mapper("gpocc", **kwargs)``: a :class:`LazyGPOccMapper` of ``checkpoint``.

    Args:
        checkpoint: The checkpoint file; default the bundled one (:func:`perception.default_checkpoint.default_checkpoint`).
        **kwargs: What :meth:`GPOccMapper.from_checkpoint` accepts besides the path; the checkpoint's
            calibrated settings, such as its occupancy threshold, and :data:`ENV_KEYFRAMES` are
            the defaults.

    Raises:
        FileNotFoundError: ``checkpoint`` does not exist.
        ValueError: Unknown or invalid keyword arguments.
    """
    if kwargs.get("config") is None and not kwargs.get("keyframe_every"):
        kwargs = {**ENV_KEYFRAMES, **kwargs}  # a fixed schedule (keyframe_every) replaces the motion rule
    return LazyGPOccMapper(default_checkpoint() if checkpoint is None else checkpoint, **kwargs)
