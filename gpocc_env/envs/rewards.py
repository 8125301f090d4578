"""Reward terms of the exploration env and the scene-level IoU they use.

Each term is weighted by :class:`~gpocc_env.envs.config.RewardConfig`; the reward is their sum and
every enabled term is reported, weighted, in ``info["reward_terms"]``:

- ``coverage``: increase of the explored floor area (m^2, Active Neural SLAM) or observed volume (m^3).
- ``occupancy``: increase of the mapper's scene-level IoU (occupied vs empty) against the ground truth
  on the *whole* scene grid (voxels labelled 255 excluded). Unobserved occupied voxels count as false
  negatives, so the term rewards both seeing more and predicting better what is seen, and it cannot be
  raised by looking away. With the oracle mapper it is the share of occupied voxels observed so far.
  It is a *privileged* reward: it reads the scene's ground truth, which a deployed agent does not
  have, so it is a training signal (and an evaluation figure), never an observation.
- ``embodied``: increase of the mapper's binary IoU on the voxels *observed so far* (the embodied
  protocol's IoU, the figure the agents' evaluation reports). Summed over an episode it is the IoU
  at the end minus the IoU after the first frames, so a policy that maximises it maximises the final
  embodied IoU: it pays for views that the mapper turns into a correct map and charges for views
  it maps badly (a new voxel predicted wrong lowers the IoU). The oracle mapper's IoU stays near 1
  (0.96-0.99: it labels what it traced, scored on the voxels the env's trace observed), so the term
  is meant for a learned mapper in the loop. Privileged like ``occupancy``. With a mapper that
  integrates only some steps (``keyframe_every``), the voxels traced in between count before they
  are mapped, so the term dips between keyframes and recovers at the next one; the episode's sum
  is unchanged.
- ``collision``: minus the weight on a step whose motion was blocked.
- ``step``: minus the weight on every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpocc_env.core.classes import EMPTY, IGNORE
from gpocc_env.envs.config import RewardConfig


def binary_iou(
    pred: np.ndarray,  # [X, Y, Z] uint8 predicted class ids
    gt: np.ndarray,  # [X, Y, Z] uint8 ground-truth class ids (255 ignored)
    mask: np.ndarray | None = None,  # [X, Y, Z] bool voxels to score, None = all
) -> float:
    """IoU of occupied (class != 0) vs empty over the scored voxels; 0 when both are empty everywhere."""
    valid = gt != IGNORE
    if mask is not None:
        valid &= mask
    p = (pred != EMPTY) & valid
    g = (gt != EMPTY) & valid
    union = int(np.count_nonzero(p | g))
    return float(np.count_nonzero(p & g)) / union if union else 0.0


@dataclass
class RewardState:
    """The quantities whose increase is rewarded, at the previous step."""

    coverage: float = 0.0
    iou: float = 0.0
    embodied_iou: float = 0.0


class RewardCalculator:
    """Turns one step's changes into weighted reward terms."""

    def __init__(self, config: RewardConfig) -> None:
        self.config = config
        self.state = RewardState()

    @property
    def needs_iou(self) -> bool:
        """Whether :meth:`step` needs the scene-level IoU (the ``occupancy`` term is on)."""
        return self.config.occupancy != 0.0

    @property
    def needs_embodied_iou(self) -> bool:
        """Whether :meth:`step` needs the IoU on the observed voxels (the ``embodied`` term is on)."""
        return self.config.embodied != 0.0

    def reset(self, coverage: float, iou: float, embodied_iou: float = 0.0) -> None:
        self.state = RewardState(coverage, iou, embodied_iou)

    def step(
        self, coverage: float, iou: float | None, collided: bool, embodied_iou: float | None = None
    ) -> dict[str, float]:
        """Weighted terms of one step (only the enabled ones); an IoU may be None when not needed."""
        c = self.config
        terms: dict[str, float] = {}
        if c.coverage != 0.0:
            terms["coverage"] = c.coverage * (coverage - self.state.coverage)
        if c.occupancy != 0.0:
            if iou is None:
                raise ValueError("RewardCalculator.step: the occupancy term is on but no IoU was given")
            terms["occupancy"] = c.occupancy * (iou - self.state.iou)
            self.state.iou = iou
        if c.embodied != 0.0:
            if embodied_iou is None:
                raise ValueError(
                    "RewardCalculator.step: the embodied term is on but no IoU on the observed voxels was given"
                )
            terms["embodied"] = c.embodied * (embodied_iou - self.state.embodied_iou)
            self.state.embodied_iou = embodied_iou
        if c.collision != 0.0:
            terms["collision"] = -c.collision * float(collided)
        if c.step != 0.0:
            terms["step"] = -c.step
        self.state.coverage = coverage
        return terms
