"""Evaluation metrics: semantic occupancy IoU / mIoU accumulated over a split."""

from gpocc_env.metrics.occupancy import OccupancyMetrics

__all__ = ["OccupancyMetrics"]
