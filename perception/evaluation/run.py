"""``evaluate(config)``: every method under both protocols in one run, then the tables and JSON.

The methods: the models given (by their role: ``gpocc_pp``, ``gpocc``, ``gpocc_fusion``,
``gpocc_no_ray_sampling``), the pruning ablation (the paper's Table 4: GPOcc at the other opacity
pruning setting, "w/o opacity pruning" for a checkpoint that prunes, "with opacity pruning" at the
paper's tau = 0.01 for one shipped unpruned; with all K anchors per ray and an unpruned row with all
K beside it where the rule merges them), and the baselines on the main model: the oracle mapper
and depth back-projection.

Each model's embodied mapper starts from its checkpoint's ``mapper_defaults`` (the decision rule
calibrated for it on the train split, :mod:`perception.checkpoints`), so the evaluation scores what
the env runs; ``embodied_occupancy_threshold`` overrides the threshold for every model.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch

from gpocc_env.core.config import StrictConfig
from perception.checkpoints import load_checkpoint
from perception.data.datasets import SequenceDataset
from perception.data.shards import read_manifest
from perception.evaluation.methods import (
    DepthBackprojectionMethod,
    ModelMethod,
    OracleMethod,
    load_model,
    with_prune_tau,
)
from perception.evaluation.protocols import evaluate_embodied, evaluate_monocular
from perception.evaluation.report import describe_rules, write_report
from perception.mapping import GPOccMapperConfig
from perception.models import GPOccModel
from perception.splatting.fields import check_occupancy_threshold

logger = logging.getLogger(__name__)

# Role of a checkpoint -> its row name in the tables (the paper's names).
ROLE_NAMES: dict[str, str] = {
    "gpocc_no_ray_sampling": "w/o volumetric ray sampling (K = 1)",
    "gpocc": "GPOcc",
    "gpocc_fusion": "+ Multi-Image Fusion",
    "gpocc_pp": "GPOcc++",
}
NO_PRUNING_NAME = "w/o opacity pruning"
PAPER_PRUNE_TAU = 0.01  # the paper's opacity-pruning threshold (sec:gs2occ)
WITH_PRUNING_NAME = f"with opacity pruning (tau = {PAPER_PRUNE_TAU})"
EmbodiedRule = Literal["checkpoint", "argmax"]
EMBODIED_RULES: tuple[str, ...] = ("checkpoint", "argmax")
CARVING_SUFFIX = " + free-space carving"  # row of ``carving_of``: ROLE_NAMES[role] + this
# The unpruned row beside the pruning ablation when the role's rule merges anchors per ray.
ALL_ANCHORS_SUFFIX = " (all K anchors)"


@dataclass(frozen=True)
class OccupancyEvalConfig(StrictConfig):
    """Attributes:
    data_dir: Evaluation data set folder (e.g. the val split).
    out_dir: Where ``results.json`` / ``results.md`` go.
    checkpoints: ``((role, path), ...)``; roles are the keys of :data:`ROLE_NAMES`.
    main: Role whose model the depth back-projection baseline uses.
    pruning_ablation_of: Role evaluated again at the other opacity-pruning setting (None = skip):
        without pruning if its checkpoint prunes, else with the paper's tau = 0.01. Where the
        role's rule merges anchors per ray (``anchors_per_ray``; the paper has no such budget), the
        ablation keeps all K and adds the unpruned row with all K (``"<role> (all K anchors)"``).
    pruning_ablation_only: Score only that ablation row, not the checkpoints themselves (to split a
        long evaluation over parallel processes; merge them with ``cli --merge``).
    carving_of: Role evaluated again with the mapper's free-space carving on (None = skip); the
        monocular protocol has no memory, so that row repeats the role's own there.
    embodied_occupancy_threshold: The embodied protocol's decision rule for the learned models'
        mappers (:attr:`~perception.mapping.GPOccMapperConfig.occupancy_threshold`):
        ``"checkpoint"`` (default) takes each checkpoint's calibrated one (argmax where it has
        none), ``"argmax"`` the paper's rule for all, a ``tau`` in (0, 1) that threshold for all
        (calibrate it on the train split: ``benchmarks/embodied_calibration.py``). The monocular
        protocol always takes the argmax.
    baselines: Also run the oracle mapper and depth back-projection.
    frame_stride: Monocular protocol: score every ``frame_stride``-th frame of each sequence.
    max_sequences: Use the first N sequences (None = all).
    device: "cpu" or "cuda".
    threads: torch threads (0 = default).
    progress: tqdm bars.
    """

    data_dir: str
    out_dir: str
    checkpoints: tuple[tuple[str, str], ...]
    main: str = "gpocc_pp"
    pruning_ablation_of: str | None = "gpocc"
    pruning_ablation_only: bool = False
    carving_of: str | None = None
    embodied_occupancy_threshold: float | EmbodiedRule = "checkpoint"
    baselines: bool = True
    frame_stride: int = 1
    max_sequences: int | None = None
    device: str = "cpu"
    threads: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        # First: with a wrong --data every other setting is moot, and a role error would hide it.
        if not Path(self.data_dir).is_dir():
            raise FileNotFoundError(
                f"OccupancyEvalConfig.data_dir: no data set folder {self.data_dir!r} "
                "(build one with `python -m perception.data.cli --split val ...`)"
            )
        object.__setattr__(self, "checkpoints", tuple((str(r), str(p)) for r, p in self.checkpoints))
        roles = [r for r, _ in self.checkpoints]
        bad = [r for r in roles if r not in ROLE_NAMES]
        if bad:
            raise ValueError(
                f"OccupancyEvalConfig.checkpoints: unknown roles {bad}; known: {sorted(ROLE_NAMES)}"
            )
        if len(set(roles)) != len(roles):
            raise ValueError(f"OccupancyEvalConfig.checkpoints: a role appears twice: {roles}")
        if self.baselines and self.main not in roles:
            raise ValueError(f"OccupancyEvalConfig.main={self.main!r} must be one of the given roles {roles}")
        if self.pruning_ablation_of is not None and self.pruning_ablation_of not in roles:
            raise ValueError(
                f"OccupancyEvalConfig.pruning_ablation_of={self.pruning_ablation_of!r} must be one of {roles} or None"
            )
        if self.carving_of is not None and self.carving_of not in roles:
            raise ValueError(
                f"OccupancyEvalConfig.carving_of={self.carving_of!r} must be one of {roles} or None"
            )
        rule = self.embodied_occupancy_threshold
        if isinstance(rule, str):
            if rule not in EMBODIED_RULES:
                raise ValueError(
                    f"OccupancyEvalConfig.embodied_occupancy_threshold must be one of {EMBODIED_RULES} or a "
                    f"threshold in (0, 1), got {rule!r}"
                )
        else:
            check_occupancy_threshold(rule, "OccupancyEvalConfig.embodied_occupancy_threshold")
        if self.pruning_ablation_only and (self.pruning_ablation_of is None or self.baselines):
            raise ValueError(
                "OccupancyEvalConfig.pruning_ablation_only needs pruning_ablation_of set and baselines=False"
            )
        if self.frame_stride < 1 or (self.max_sequences is not None and self.max_sequences < 1):
            raise ValueError("OccupancyEvalConfig: frame_stride and max_sequences must be >= 1")
        for _, path in self.checkpoints:
            if not Path(path).is_file():
                raise FileNotFoundError(f"OccupancyEvalConfig: checkpoint {path} does not exist")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["checkpoints"] = [list(c) for c in self.checkpoints]
        return d


def pruning_ablation(model: GPOccModel) -> tuple[str, float]:
    """The pruning ablation's row name and opacity threshold: the other setting than the model's."""
    if model.config.prune_tau > 0:
        return NO_PRUNING_NAME, 0.0
    return WITH_PRUNING_NAME, PAPER_PRUNE_TAU


def evaluate(config: OccupancyEvalConfig) -> dict[str, Any]:
    """Run every method on both protocols; write ``results.json`` and ``results.md``; return the results."""
    if config.threads:
        torch.set_num_threads(config.threads)
    data = SequenceDataset(config.data_dir)
    manifest = read_manifest(Path(config.data_dir))
    loaded = {role: load_checkpoint(path, device=config.device) for role, path in config.checkpoints}
    models = {role: c.model for role, c in loaded.items()}
    defaults = {role: c.mapper_defaults for role, c in loaded.items()}
    rule = config.embodied_occupancy_threshold

    def mapper_config(role: str, **fields: Any) -> GPOccMapperConfig:
        settings = {**defaults[role], **fields}
        if rule != "checkpoint":
            settings["occupancy_threshold"] = None if rule == "argmax" else rule
        return GPOccMapperConfig.from_dict(settings)

    methods: list[Any] = []
    params: dict[str, int | None] = {}
    rules: dict[str, float | None] = {}
    if config.baselines:
        methods.append(OracleMethod())
        params[OracleMethod.name] = None
    for role in ROLE_NAMES:  # table order
        if role in models and not config.pruning_ablation_only:
            settings = mapper_config(role)
            methods.append(ModelMethod(ROLE_NAMES[role], models[role], config.device, settings))
            params[ROLE_NAMES[role]] = models[role].num_parameters()["total"]
            rules[ROLE_NAMES[role]] = settings.occupancy_threshold
    pruning_names: list[str] = []
    if config.pruning_ablation_of is not None:
        role = config.pruning_ablation_of
        pruning_name, prune_tau = pruning_ablation(models[role])
        settings = mapper_config(role)
        pair = [(pruning_name, with_prune_tau(models[role], prune_tau))]  # same weights: no second read
        if settings.anchors_per_ray is not None:
            # The paper's Table 4 has no per-ray budget: both rows of the pair keep all K anchors,
            # so that they differ in the pruning alone (the budgeted mapper prunes inside its merge).
            settings = settings.replace(anchors_per_ray=None)
            pair.append((ROLE_NAMES[role] + ALL_ANCHORS_SUFFIX, models[role]))
            logger.info(
                "pruning ablation of %s: both rows with all K anchors per ray (no per-ray merge)", role
            )
        for name, model in pair:
            methods.append(ModelMethod(name, model, config.device, settings))
            params[name] = models[role].num_parameters()["total"]
            rules[name] = settings.occupancy_threshold
            pruning_names.append(name)
    if config.carving_of is not None:
        name = ROLE_NAMES[config.carving_of] + CARVING_SUFFIX
        carving = mapper_config(config.carving_of, free_space_carving=True)
        methods.append(ModelMethod(name, models[config.carving_of], config.device, carving))
        params[name] = models[config.carving_of].num_parameters()["total"]
        rules[name] = carving.occupancy_threshold
    if config.baselines:
        name = DepthBackprojectionMethod.name
        methods.append(
            DepthBackprojectionMethod(
                load_model(dict(config.checkpoints)[config.main], device=config.device), config.device
            )
        )
        params[name] = params[ROLE_NAMES[config.main]]
    t0 = time.perf_counter()
    mono = evaluate_monocular(methods, data, config.frame_stride, config.max_sequences, config.progress)
    emb = evaluate_embodied(methods, data, config.max_sequences, config.progress)
    n_seq = len(data) if config.max_sequences is None else min(config.max_sequences, len(data))
    results = {
        "monocular": {k: v.summary() for k, v in mono.items()},
        "embodied": {k: v.summary() for k, v in emb.items()},
        "params": params,
        "embodied_rules": rules,
        "ablation_sampling_pruning": [
            ROLE_NAMES["gpocc_no_ray_sampling"],
            *pruning_names,
            ROLE_NAMES["gpocc"],
        ],
        "ablation_components": [ROLE_NAMES["gpocc"], ROLE_NAMES["gpocc_fusion"], ROLE_NAMES["gpocc_pp"]],
        "meta": {
            "data": f"{config.data_dir} (split {manifest['config']['split']}, {n_seq} sequences x "
            f"{manifest['config']['frames_per_sequence']} frames, {manifest['config']['image_size']} px)",
            "monocular frames scored": next(iter(mono.values())).frames if mono else 0,
            "frame stride (monocular)": config.frame_stride,
            "embodied decision rule": describe_rules(rules),
            "checkpoints": ", ".join(f"{r}={p}" for r, p in config.checkpoints),
            "device": f"{config.device}, {torch.get_num_threads()} threads",
            "evaluation time (s)": round(time.perf_counter() - t0, 1),
        },
        "config": config.to_dict(),
    }
    write_report(results, config.out_dir)
    return results
