"""``evaluate(config)``: every method under both protocols in one run, then the tables and JSON.

The methods: the models given (by their role: ``gpocc_pp``, ``gpocc``, ``gpocc_fusion``,
``gpocc_no_ray_sampling``), "without opacity pruning" (GPOcc with tau = 0, as the paper's Table 4),
and the baselines on the main model: the oracle mapper and depth back-projection.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from perception.data.datasets import SequenceDataset
from perception.data.shards import read_manifest
from perception.evaluation.methods import DepthBackprojectionMethod, ModelMethod, OracleMethod, load_model
from perception.evaluation.protocols import evaluate_embodied, evaluate_monocular
from perception.evaluation.report import write_report
from perception.mapping import GPOccMapperConfig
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
CARVING_SUFFIX = " + free-space carving"  # row of ``carving_of``: ROLE_NAMES[role] + this


@dataclass(frozen=True)
class EvalConfig:
    """Attributes:
    data_dir: Evaluation data set folder (e.g. the val split).
    out_dir: Where ``results.json`` / ``results.md`` go.
    checkpoints: ``((role, path), ...)``; roles are the keys of :data:`ROLE_NAMES`.
    main: Role whose model the depth back-projection baseline uses.
    no_pruning_of: Role evaluated again with opacity pruning off (None = skip).
    no_pruning_only: Score only that no-pruning variant, not the checkpoints themselves (to split a
        long evaluation over parallel processes; merge them with ``cli --merge``).
    carving_of: Role evaluated again with the mapper's free-space carving on (None = skip); the
        monocular protocol has no memory, so that row repeats the role's own there.
    embodied_occupancy_threshold: The embodied protocol's decision rule for every learned model's
        mapper (:attr:`~perception.mapping.GPOccMapperConfig.occupancy_threshold`): None (the
        paper's argmax) or a ``tau`` calibrated on the train split
        (``benchmarks/embodied_calibration.py``). The monocular protocol always takes the argmax.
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
    no_pruning_of: str | None = "gpocc"
    no_pruning_only: bool = False
    carving_of: str | None = None
    embodied_occupancy_threshold: float | None = None
    baselines: bool = True
    frame_stride: int = 1
    max_sequences: int | None = None
    device: str = "cpu"
    threads: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "checkpoints", tuple((str(r), str(p)) for r, p in self.checkpoints))
        roles = [r for r, _ in self.checkpoints]
        bad = [r for r in roles if r not in ROLE_NAMES]
        if bad:
            raise ValueError(f"EvalConfig.checkpoints: unknown roles {bad}; known: {sorted(ROLE_NAMES)}")
        if len(set(roles)) != len(roles):
            raise ValueError(f"EvalConfig.checkpoints: a role appears twice: {roles}")
        if self.baselines and self.main not in roles:
            raise ValueError(f"EvalConfig.main={self.main!r} must be one of the given roles {roles}")
        if self.no_pruning_of is not None and self.no_pruning_of not in roles:
            raise ValueError(
                f"EvalConfig.no_pruning_of={self.no_pruning_of!r} must be one of {roles} or None"
            )
        if self.carving_of is not None and self.carving_of not in roles:
            raise ValueError(f"EvalConfig.carving_of={self.carving_of!r} must be one of {roles} or None")
        check_occupancy_threshold(
            self.embodied_occupancy_threshold, "EvalConfig.embodied_occupancy_threshold"
        )
        if self.no_pruning_only and (self.no_pruning_of is None or self.baselines):
            raise ValueError("EvalConfig.no_pruning_only needs no_pruning_of set and baselines=False")
        if self.frame_stride < 1 or (self.max_sequences is not None and self.max_sequences < 1):
            raise ValueError("EvalConfig: frame_stride and max_sequences must be >= 1")
        for _, path in self.checkpoints:
            if not Path(path).is_file():
                raise FileNotFoundError(f"EvalConfig: checkpoint {path} does not exist")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["checkpoints"] = [list(c) for c in self.checkpoints]
        return d


def evaluate(config: EvalConfig) -> dict[str, Any]:
    """Run every method on both protocols; write ``results.json`` and ``results.md``; return the results."""
    if config.threads:
        torch.set_num_threads(config.threads)
    data = SequenceDataset(config.data_dir)
    manifest = read_manifest(Path(config.data_dir))
    models = {role: load_model(path, device=config.device) for role, path in config.checkpoints}
    methods: list[Any] = []
    params: dict[str, int | None] = {}
    tau = config.embodied_occupancy_threshold
    mapper_config = GPOccMapperConfig(occupancy_threshold=tau)
    if config.baselines:
        methods.append(OracleMethod())
        params[OracleMethod.name] = None
    for role in ROLE_NAMES:  # table order
        if role in models and not config.no_pruning_only:
            methods.append(ModelMethod(ROLE_NAMES[role], models[role], config.device, mapper_config))
            params[ROLE_NAMES[role]] = models[role].num_parameters()["total"]
    if config.no_pruning_of is not None:
        path = dict(config.checkpoints)[config.no_pruning_of]
        methods.append(
            ModelMethod(
                NO_PRUNING_NAME,
                load_model(path, prune_tau=0.0, device=config.device),
                config.device,
                mapper_config,
            )
        )
        params[NO_PRUNING_NAME] = models[config.no_pruning_of].num_parameters()["total"]
    if config.carving_of is not None:
        name = ROLE_NAMES[config.carving_of] + CARVING_SUFFIX
        methods.append(
            ModelMethod(
                name,
                models[config.carving_of],
                config.device,
                mapper_config=GPOccMapperConfig(free_space_carving=True, occupancy_threshold=tau),
            )
        )
        params[name] = models[config.carving_of].num_parameters()["total"]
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
        "ablation_sampling_pruning": [
            ROLE_NAMES["gpocc_no_ray_sampling"],
            NO_PRUNING_NAME,
            ROLE_NAMES["gpocc"],
        ],
        "ablation_components": [ROLE_NAMES["gpocc"], ROLE_NAMES["gpocc_fusion"], ROLE_NAMES["gpocc_pp"]],
        "meta": {
            "data": f"{config.data_dir} (split {manifest['config']['split']}, {n_seq} sequences x "
            f"{manifest['config']['frames_per_sequence']} frames, {manifest['config']['image_size']} px)",
            "monocular frames scored": next(iter(mono.values())).frames if mono else 0,
            "frame stride (monocular)": config.frame_stride,
            "embodied decision rule": "argmax (paper)"
            if tau is None
            else f"occupied when 1 - p_empty > {tau}",
            "checkpoints": ", ".join(f"{r}={p}" for r, p in config.checkpoints),
            "device": f"{config.device}, {torch.get_num_threads()} threads",
            "evaluation time (s)": round(time.perf_counter() - t0, 1),
        },
        "config": config.to_dict(),
    }
    write_report(results, config.out_dir)
    return results
