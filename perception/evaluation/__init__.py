"""Evaluation: monocular and embodied protocols, baselines, ablations, paper-layout tables."""

from __future__ import annotations

from perception.evaluation.methods import DepthBackprojectionMethod, ModelMethod, OracleMethod, load_model
from perception.evaluation.protocols import (
    ProtocolResult,
    evaluate_embodied,
    evaluate_monocular,
    sequence_frames,
)
from perception.evaluation.report import write_report
from perception.evaluation.run import ROLE_NAMES, OccupancyEvalConfig, evaluate

__all__ = [
    "ROLE_NAMES",
    "DepthBackprojectionMethod",
    "ModelMethod",
    "OccupancyEvalConfig",
    "OracleMethod",
    "ProtocolResult",
    "evaluate",
    "evaluate_embodied",
    "evaluate_monocular",
    "load_model",
    "sequence_frames",
    "write_report",
]
