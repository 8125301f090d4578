"""Save and load GPOcc / GPOcc++ checkpoints, config inside, without arbitrary pickles.

A checkpoint is a plain dict written with ``torch.save``::

    {"format": "gpocc-env/gpocc-checkpoint", "format_version": 1, "package_version": "0.1.0",
     "config": GPOccConfig.to_dict(), "state_dict": {...tensors...}, "extra": {...plain values...},
     "mapper_defaults": {...GPOccMapperConfig fields...}}

and read back with ``torch.load(weights_only=True)``, which only un-pickles tensors and plain
containers: a file cannot run code on load. ``extra`` (e.g. the training step, metrics) must hold
only str / int / float / bool / None / lists / dicts / tensors.

``mapper_defaults`` (optional; older files have none) holds the embodied mapper settings calibrated
for these weights on the train split, e.g. ``{"occupancy_threshold": 0.999}``
(``benchmarks/embodied_calibration.py``): a decision rule fitted to one checkpoint belongs with it,
not in a global default. :meth:`perception.mapping.GPOccMapper.from_checkpoint` and the evaluation
start from them; a setting given explicitly wins.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import torch

from gpocc_env.core.files import atomic_path
from perception.mapping.config import GPOccMapperConfig
from perception.models.config import GPOccConfig
from perception.models.gpocc import GPOccModel

logger = logging.getLogger(__name__)

CHECKPOINT_FORMAT: str = "gpocc-env/gpocc-checkpoint"
CHECKPOINT_FORMAT_VERSION: int = 1
_REQUIRED_KEYS: tuple[str, ...] = ("format", "format_version", "package_version", "config", "state_dict")


class CheckpointError(RuntimeError):
    """A file that is not a GPOcc checkpoint of this package, or one it cannot load."""


def package_version() -> str:
    try:
        return metadata.version("gpocc-env")
    except metadata.PackageNotFoundError:  # pragma: no cover - source tree without install
        return "0+unknown"


@dataclass
class LoadedCheckpoint:
    """What :func:`load_checkpoint` returns.

    Attributes:
        model: The model, weights loaded, in eval mode, on the requested device.
        config: Its configuration.
        extra: The ``extra`` dict given to :func:`save_checkpoint`.
        package_version: Version of gpocc-env that wrote the file.
        mapper_defaults: The embodied mapper settings calibrated for these weights (module docstring).
    """

    model: GPOccModel
    config: GPOccConfig
    extra: dict[str, Any] = field(default_factory=dict)
    package_version: str = ""
    mapper_defaults: dict[str, Any] = field(default_factory=dict)


def save_checkpoint(
    path: str | Path,
    model: GPOccModel,
    config: GPOccConfig | None = None,
    extra: dict[str, Any] | None = None,
    mapper_defaults: dict[str, Any] | None = None,
) -> Path:
    """Write ``model``'s weights and config to ``path`` (parent folders are created).

    Args:
        path: Destination file (conventionally ``*.pt``).
        model: The model to save.
        config: Its config; defaults to ``model.config`` and must equal it when given.
        extra: Plain values stored alongside (training step, metrics, ...).
        mapper_defaults: :class:`~perception.mapping.GPOccMapperConfig` fields calibrated for these
            weights (module docstring); checked here, so a bad one fails on save, not on load.
    """
    config = model.config if config is None else config
    if config != model.config:
        raise ValueError("save_checkpoint: config differs from model.config; pass the model's own config")
    mapper_defaults = dict(mapper_defaults or {})
    if mapper_defaults:
        check_mapper_defaults(mapper_defaults, "save_checkpoint mapper_defaults")
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "package_version": package_version(),
        "config": config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "extra": dict(extra or {}),
        "mapper_defaults": mapper_defaults,
    }
    path = Path(path)
    # A unique temporary file, then os.replace: a crash never leaves a half-written checkpoint, and
    # two processes saving the same path never write into one temporary file.
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    logger.info("saved checkpoint %s", path)
    return path


def check_mapper_defaults(defaults: dict[str, Any], where: str) -> None:
    """Raise ValueError, naming ``where``, unless ``defaults`` builds a valid mapper config."""
    try:
        GPOccMapperConfig.from_dict(defaults)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: not valid GPOccMapperConfig fields ({exc})") from exc


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checked raw payload of a checkpoint file (no model built).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        CheckpointError: the file is not ours, was written by an incompatible format version, or
            lacks required keys.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"GPOcc checkpoint {path} does not exist")
    if path.stat().st_size == 0:
        raise CheckpointError(f"{path} is empty (0 bytes): a truncated or unfinished write, not a checkpoint")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors, zip errors, unsafe globals: all mean "not ours"
        raise CheckpointError(
            describe_load_failure(path, exc)
            + " (write checkpoints with perception.checkpoints.save_checkpoint)"
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{path} is not a GPOcc checkpoint of gpocc-env (no 'format': {CHECKPOINT_FORMAT!r} entry); "
            "write checkpoints with perception.checkpoints.save_checkpoint"
        )
    missing = [k for k in _REQUIRED_KEYS if k not in payload]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks required keys {missing}")
    if payload["format_version"] != CHECKPOINT_FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {payload['format_version']} (written by gpocc-env "
            f"{payload['package_version']}) is not supported; this is gpocc-env {package_version()}, "
            f"format version {CHECKPOINT_FORMAT_VERSION}"
        )
    return payload


def describe_load_failure(path: Path, exc: Exception, what: str = "a GPOcc checkpoint of gpocc-env") -> str:
    """Why ``torch.load(weights_only=True)`` refused ``path``, without torch's advice to retry unsafely.

    Torch's message for a refused pickle suggests ``weights_only=False``, which would run whatever
    code the file holds: that advice is not relayed.

    Args:
        path: The file.
        exc: What ``torch.load`` raised.
        what: What the file should have been, for the message.
    """
    text = str(exc)
    if "weights only load failed" in text.lower() or "weights_only" in text:
        return (
            f"{path} is not {what}, or not one to trust: it holds objects other than tensors and "
            "plain values, which are not loaded"
        )
    if isinstance(exc, EOFError) or "central directory" in text or "zip archive" in text:
        return (
            f"{path} is truncated or damaged ({type(exc).__name__}): not a readable {what.split(' ', 1)[-1]}"
        )
    return f"{path} is not {what} (not a file torch.save wrote: {type(exc).__name__})"


def check_finite_weights(state: dict[str, Any], where: str | Path) -> None:
    """Raise :class:`CheckpointError` naming the first floating tensor of ``state`` with a NaN or inf."""
    for name, tensor in state.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point():
            bad = ~torch.isfinite(tensor)
            if bool(bad.any()):
                n = int(bad.sum())
                raise CheckpointError(
                    f"{where}: weight {name!r} holds {n} non-finite value(s) (NaN / inf) of "
                    f"{tensor.numel()}: a diverged training run; use an earlier checkpoint"
                )


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> LoadedCheckpoint:
    """Build the model a checkpoint describes and load its weights (strictly: every key must match).

    Raises:
        CheckpointError: see :func:`read_checkpoint`; also for a config this version cannot build,
            weights that do not match the architecture, or weights holding NaN / inf.
    """
    payload = read_checkpoint(path)
    if not isinstance(payload["state_dict"], dict):
        raise CheckpointError(f"{path}: its 'state_dict' is not a dict of tensors")
    check_finite_weights(payload["state_dict"], path)
    try:
        config = GPOccConfig.from_dict(payload["config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(
            f"{path}: its config cannot be built by gpocc-env {package_version()} "
            f"(written by {payload['package_version']}): {exc}"
        ) from exc
    model = GPOccModel(config)
    try:
        result = model.load_state_dict(payload["state_dict"], strict=False)
    except RuntimeError as exc:  # shape mismatches
        raise CheckpointError(f"{path}: weights do not match the model its config builds: {exc}") from exc
    if result.missing_keys or result.unexpected_keys:
        raise CheckpointError(
            f"{path}: weights do not match the model its config builds "
            f"(missing {result.missing_keys[:5]}, unexpected {result.unexpected_keys[:5]})"
        )
    mapper_defaults = dict(payload.get("mapper_defaults") or {})
    try:
        check_mapper_defaults(mapper_defaults, f"{path}: its mapper_defaults")
    except ValueError as exc:
        raise CheckpointError(
            f"{exc}; re-save it with valid ones (perception.checkpoints.save_checkpoint)"
        ) from exc
    model.to(device).eval()
    return LoadedCheckpoint(
        model, config, dict(payload.get("extra", {})), str(payload["package_version"]), mapper_defaults
    )
