"""``export_policy``: copy a trained policy, weights only, with its env's config, to ship it or retarget it.

A shipped policy (``assets/policies/<name>/``) is its ``policy.pt`` without the optimizer state, its
``policy.json`` (:mod:`agents.sb3.policy_io`) and the run's ``train_config.json``
(:class:`~agents.sb3.config.PolicyTrainConfig`), so that the evaluation builds the env it was trained
in. This module sits above both, which therefore do not import each other's way back.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from agents.sb3.config import PolicyTrainConfig, train_config_path
from agents.sb3.policy_io import POLICY_FILE, config_path_for, read_policy_files
from gpocc_env.core.files import atomic_path, atomic_write_text


def export_policy(path: str | Path, out_dir: str | Path, mapper_checkpoint: str | None = None) -> Path:
    """Copy the policy at ``path`` into ``out_dir`` for shipping: ``policy.pt`` with the weights only (no
    optimizer state: a third of the size; resuming from it starts a fresh optimizer), ``policy.json``
    and the run's ``train_config.json`` (:func:`agents.sb3.config.train_config_path`), which holds
    the env the policy was trained in. Returns the new ``policy.pt``.

    Args:
        path: A ``policy.pt`` of a training run.
        out_dir: The folder to write.
        mapper_checkpoint: With a learned-mapper policy, the GPOcc++ checkpoint its env reads from now
            on (the copy's ``train_config.json`` names it; e.g. a model fine-tuned on the policy's
            walks, for the next round of active data); None keeps the run's.

    Raises:
        FileNotFoundError: No ``train_config.json`` beside the policy or one folder up, or no file at
            ``mapper_checkpoint``.
        ValueError: ``mapper_checkpoint`` for a policy whose env has no learned mapper.
    """
    config, payload = read_policy_files(path)
    run_config = train_config_path(path)
    if run_config is None:
        raise FileNotFoundError(
            f"export_policy: no train_config.json beside {path} or one folder up; a shipped policy needs "
            "the env it was trained in"
        )
    train_config = None
    if mapper_checkpoint is not None:
        train_config = PolicyTrainConfig.load_json(run_config)
        if train_config.env.mapper != "gpocc":
            raise ValueError(
                f"export_policy: {run_config} trains with mapper={train_config.env.mapper!r}; "
                "mapper_checkpoint applies to a learned-mapper (mapper='gpocc') policy only"
            )
        if not Path(mapper_checkpoint).is_file():
            raise FileNotFoundError(f"export_policy: no mapper checkpoint at {mapper_checkpoint!r}")
        train_config = train_config.replace(
            env=train_config.env.replace(mapper_checkpoint=str(mapper_checkpoint))
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dst = out / POLICY_FILE
    with atomic_path(dst) as tmp:
        torch.save({**payload, "optimizer": None}, tmp)
    atomic_write_text(config_path_for(dst), json.dumps(config, indent=1) + "\n")
    if train_config is None:
        atomic_write_text(out / run_config.name, run_config.read_text(encoding="utf-8"))
    else:
        train_config.save_json(out / run_config.name)
    return dst
