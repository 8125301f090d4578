"""Scripted-walk occupancy evaluation: coverage over steps, collisions, IoU / mIoU; tables, plots, videos."""

from agents.evaluation.report import markdown_report, plot_curves, write_outputs
from agents.evaluation.runner import EpisodeRecord, EvalResults, PolicyEvalConfig, run_scripted_eval

__all__ = [
    "EpisodeRecord",
    "EvalResults",
    "PolicyEvalConfig",
    "markdown_report",
    "plot_curves",
    "run_scripted_eval",
    "write_outputs",
]
