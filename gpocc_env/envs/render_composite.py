"""The ``render_mode="rgb_array"`` picture: camera view | mapper's semantic map | ground-truth map.

The two maps are allocentric top-down views of the scene grid (north up), coloured with the paper's
class colours; the mapper's shows unobserved columns dark, the agent's trajectory in red and the
agent as a white dot with a short heading tick.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

from gpocc_env.agent.motion import AgentPose
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.envs.topdown import colorize_topdown, semantic_topdown

_BACKGROUND = (20, 20, 20)


def _fit(img: np.ndarray, size: int) -> tuple[Image.Image, float, tuple[int, int]]:
    """Nearest-neighbour scale of ``img`` into a ``size`` square, centred; returns (image, scale, offset)."""
    h, w = img.shape[:2]
    scale = size / max(h, w)
    nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
    canvas = Image.new("RGB", (size, size), _BACKGROUND)
    off = ((size - nw) // 2, (size - nh) // 2)
    canvas.paste(Image.fromarray(img).resize((nw, nh), Image.NEAREST), off)
    return canvas, scale, off


def _to_pixels(
    xy: np.ndarray,  # [N, 2] world
    grid: VoxelGridSpec,
    scale: float,
    off: tuple[int, int],
) -> list[tuple[float, float]]:
    """World xy -> pixel coordinates of a :func:`colorize_topdown` image fitted by :func:`_fit`."""
    gx = (xy[:, 0] - grid.origin[0]) / grid.voxel_size
    gy = grid.shape[1] - (xy[:, 1] - grid.origin[1]) / grid.voxel_size  # north up
    return [(off[0] + x * scale, off[1] + y * scale) for x, y in zip(gx, gy, strict=True)]


class CompositeRenderer:
    """Draws the composite frame; the ground-truth map is coloured once per scene."""

    def __init__(self, panel_size: int = 256) -> None:
        self.panel = int(panel_size)
        self._gt_key: int | None = None
        self._gt_img: np.ndarray | None = None

    def draw(
        self,
        rgb: np.ndarray,  # [H, W, 3] uint8 camera 0
        grid: VoxelGridSpec,
        gt_labels: np.ndarray,  # [X, Y, Z] uint8 ground truth
        pred_labels: np.ndarray | None,  # [X, Y, Z] uint8 mapper, None without mapper
        pred_observed: np.ndarray | None,  # [X, Y, Z] bool mapper evidence
        trajectory: list[np.ndarray],  # each [2] world xy
        pose: AgentPose,
    ) -> np.ndarray:
        """``[P, 3P, 3]`` uint8 composite."""
        p = self.panel
        view, _, _ = _fit(rgb, p)
        if self._gt_key != id(gt_labels) or self._gt_img is None:
            self._gt_img = colorize_topdown(semantic_topdown(gt_labels))
            self._gt_key = id(gt_labels)
        gt_panel, scale, off = _fit(self._gt_img, p)
        if pred_labels is not None:
            pred_img = colorize_topdown(semantic_topdown(pred_labels, pred_observed))
            pred_panel, _, _ = _fit(pred_img, p)
        else:
            pred_panel = Image.new("RGB", (p, p), _BACKGROUND)
        for panel in (pred_panel, gt_panel):
            self._draw_agent(ImageDraw.Draw(panel), grid, scale, off, trajectory, pose)
        out = Image.new("RGB", (3 * p, p))
        for i, panel in enumerate((view, pred_panel, gt_panel)):
            out.paste(panel, (i * p, 0))
        return np.asarray(out, dtype=np.uint8)

    @staticmethod
    def _draw_agent(
        draw: ImageDraw.ImageDraw,
        grid: VoxelGridSpec,
        scale: float,
        off: tuple[int, int],
        trajectory: list[np.ndarray],
        pose: AgentPose,
    ) -> None:
        if len(trajectory) >= 2:
            draw.line(_to_pixels(np.asarray(trajectory), grid, scale, off), fill=(230, 30, 30), width=2)
        head = np.array(
            [[pose.x, pose.y], [pose.x + 0.4 * math.cos(pose.yaw), pose.y + 0.4 * math.sin(pose.yaw)]]
        )
        (cx, cy), (hx, hy) = _to_pixels(head, grid, scale, off)
        r = 3
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=(255, 255, 255))
        draw.line([(cx, cy), (hx, hy)], fill=(255, 255, 255), width=2)
