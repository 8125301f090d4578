"""The resumable training state ``train_state.pt``: weights, optimiser, step, RNG, data position.

Written atomically (temporary file + rename) and read with ``torch.load(weights_only=True)``.
The data position is the global step alone (:mod:`perception.training.schedule` makes the data
order a function of it), stored together with the seed for the check on resume.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch

from gpocc_env.core.files import atomic_path

logger = logging.getLogger(__name__)

STATE_FORMAT = "gpocc-env/train-state"
STATE_FORMAT_VERSION = 1
STATE_NAME = "train_state.pt"

# Fields that may differ between an interrupted run and its resumption.
RESUME_FREE_FIELDS: frozenset[str] = frozenset(
    {"resume", "progress", "num_threads", "device", "max_steps_this_run", "checkpoint_every", "log_every"}
)


class TrainStateError(RuntimeError):
    """A training state that cannot be resumed (the message says why and what to do)."""


def save_state(
    path: Path,
    step: int,
    config_dict: dict[str, Any],
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
) -> Path:
    payload = {
        "format": STATE_FORMAT,
        "format_version": STATE_FORMAT_VERSION,
        "step": int(step),
        "config": config_dict,
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": optimizer.state_dict(),
        "scheduler": {"step": int(step)},
        "rng": {
            "torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        },
        "data": {"next_step": int(step), "seed": int(config_dict["seed"])},
    }
    path = Path(path)
    with atomic_path(path) as tmp:  # unique per process and call, replaced in one step
        torch.save(payload, tmp)
    return path


def load_state(
    path: Path, config_dict: dict[str, Any], added_defaults: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Read ``path`` and check that it belongs to the same run (config equal up to the free fields).

    ``added_defaults``: config fields newer than some states, with their defaults; a state written before
    a field existed counts as having its default (so an older run still resumes).
    """
    from perception.checkpoints import describe_load_failure  # checkpoints imports the model package

    path = Path(path)
    if path.is_file() and path.stat().st_size == 0:
        raise TrainStateError(
            f"{path} is empty (0 bytes): a truncated or unfinished write; delete it to start the run from scratch"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise TrainStateError(
            f"{describe_load_failure(path, err, 'a gpocc-env training state')}; delete it to start the run "
            "from scratch"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != STATE_FORMAT:
        raise TrainStateError(f"{path} is not a gpocc-env training state; delete it or use another out_dir")
    if payload.get("format_version") != STATE_FORMAT_VERSION:
        raise TrainStateError(
            f"{path}: training state format {payload.get('format_version')} is not supported"
        )
    old_config = {**(added_defaults or {}), **payload["config"]}
    old = {k: v for k, v in old_config.items() if k not in RESUME_FREE_FIELDS}
    new = {k: v for k, v in config_dict.items() if k not in RESUME_FREE_FIELDS}
    if old != new:
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        raise TrainStateError(
            f"{path} was written by a run with another config (fields {diff} differ); "
            "resume with the same settings, or use another out_dir"
        )
    return payload


def restore_rng(payload: dict[str, Any]) -> None:
    torch.set_rng_state(payload["rng"]["torch"])
    cuda = payload["rng"].get("cuda") or []
    if cuda and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(cuda)
