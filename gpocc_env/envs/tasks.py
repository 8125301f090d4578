"""Tasks of the exploration env: what an episode rewards and when it ends (Minigrid-style: one small class each).

The env runs the world (motion, rendering, the frame trace, the mapper) and hands each step's
outcome to its task as a :class:`StepOutcome`; the task returns the weighted reward terms (their sum
is the reward, each reported in ``info["reward_terms"]``) and whether the episode is over. A new
task is a subclass of :class:`Task` with ``reset`` and ``step`` (and ``from_config`` when it reads
the env's config), named in :data:`TASKS` for ``gym.make("GPOcc/Explore-v0", task="...")``:

- ``"explore"`` (:class:`ExploreTask`, the default): the weighted terms of ``RewardConfig``
  (coverage, occupancy, embodied, collision, step; :mod:`gpocc_env.envs.rewards`); ends on ``stop`` or at
  ``coverage_target``.
- ``"coverage_target"`` (:class:`CoverageTargetTask`, ``GPOcc/ExploreCoverageTarget-v0``): a sparse
  success reward once the explored floor ratio reaches a target, a small per-step cost.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from gpocc_env.envs.config import ExploreConfig, RewardConfig
from gpocc_env.envs.coverage import CoverageStats
from gpocc_env.envs.rewards import RewardCalculator


@dataclass(frozen=True)
class StepOutcome:
    """What one step (or the reset) did, as a task sees it.

    Attributes:
        coverage: Explored floor and observed volume so far.
        scene_iou: The mapper's binary IoU on the whole scene grid, when the task asked for it
            (:attr:`Task.needs_scene_iou`), else None.
        embodied_iou: The mapper's binary IoU on the voxels observed so far, when the task asked
            for it (:attr:`Task.needs_embodied_iou`), else None.
        collided: The motion was blocked this step.
        stopped: The agent took the ``stop`` action.
        steps: Steps taken this episode (0 at reset).
    """

    coverage: CoverageStats
    scene_iou: float | None = None
    collided: bool = False
    stopped: bool = False
    steps: int = 0
    embodied_iou: float | None = None


class Task(ABC):
    """Reward and termination of an episode (see the module docstring)."""

    needs_scene_iou: bool = False
    """Whether :class:`StepOutcome` must carry the scene IoU (it costs a scoring pass per step)."""
    needs_embodied_iou: bool = False
    """Whether :class:`StepOutcome` must carry the IoU on the observed voxels (a scoring pass too)."""

    @classmethod
    def from_config(cls, config: ExploreConfig, **kwargs: Any) -> Task:
        """The task for an env of ``config``; default: the class built from ``kwargs`` alone."""
        return cls(**kwargs)

    @abstractmethod
    def reset(self, start: StepOutcome) -> None:
        """Start an episode from the state after the first frames."""

    @abstractmethod
    def step(self, outcome: StepOutcome) -> tuple[dict[str, float], bool]:
        """``(weighted reward terms, terminated)`` of one step."""


class ExploreTask(Task):
    """Dense exploration reward (``RewardConfig`` terms); ends on ``stop`` or at ``coverage_target``.

    Args:
        reward: The reward terms and weights.
        coverage_target: End once the explored floor ratio reaches this; None: never.
    """

    def __init__(self, reward: RewardConfig, coverage_target: float | None = None) -> None:
        self.reward = reward
        self.coverage_target = coverage_target
        self._calc = RewardCalculator(reward)
        self.needs_scene_iou = self._calc.needs_iou
        self.needs_embodied_iou = self._calc.needs_embodied_iou

    @classmethod
    def from_config(cls, config: ExploreConfig, **kwargs: Any) -> ExploreTask:
        if kwargs:
            raise ValueError(
                f"task='explore' takes no task_kwargs (got {sorted(kwargs)}); set reward= and coverage_target="
            )
        return cls(config.reward, config.coverage_target)

    def _coverage(self, stats: CoverageStats) -> float:
        return stats.explored_m2 if self.reward.coverage_kind == "area" else stats.observed_m3

    def reset(self, start: StepOutcome) -> None:
        self._calc.reset(self._coverage(start.coverage), start.scene_iou or 0.0, start.embodied_iou or 0.0)

    def step(self, outcome: StepOutcome) -> tuple[dict[str, float], bool]:
        terms = self._calc.step(
            self._coverage(outcome.coverage), outcome.scene_iou, outcome.collided, outcome.embodied_iou
        )
        target = self.coverage_target
        reached = target is not None and outcome.coverage.explored_ratio >= target
        return terms, bool(outcome.stopped or reached)


class CoverageTargetTask(Task):
    """Sparse: ``success`` once the explored floor ratio reaches ``target`` (then the episode ends).

    Args:
        target: Explored floor ratio to reach, in (0, 1].
        success: Reward on the step that reaches it.
        step_cost: Subtracted every step (a shorter route scores higher).
    """

    def __init__(self, target: float = 0.8, success: float = 1.0, step_cost: float = 0.01) -> None:
        if not 0.0 < target <= 1.0:
            raise ValueError(f"CoverageTargetTask.target must be in (0, 1], got {target}")
        if step_cost < 0:
            raise ValueError(f"CoverageTargetTask.step_cost must be >= 0, got {step_cost}")
        self.target, self.success, self.step_cost = float(target), float(success), float(step_cost)

    def reset(self, start: StepOutcome) -> None:
        pass

    def step(self, outcome: StepOutcome) -> tuple[dict[str, float], bool]:
        reached = outcome.coverage.explored_ratio >= self.target
        terms = {"success": self.success * float(reached), "step": -self.step_cost}
        return terms, bool(reached or outcome.stopped)


TASKS: dict[str, type[Task]] = {"explore": ExploreTask, "coverage_target": CoverageTargetTask}


def make_task(spec: str | Task, config: ExploreConfig, kwargs: Mapping[str, Any] | None = None) -> Task:
    """The task ``spec`` names (:data:`TASKS`), built for ``config``; a :class:`Task` is returned as is.

    Raises:
        ValueError: Unknown name, invalid ``kwargs``, or ``kwargs`` with a task object.
    """
    if isinstance(spec, Task):
        if kwargs:
            raise ValueError(
                f"ExploreConfig.task_kwargs {sorted(kwargs)} need a task name, not a Task object"
            )
        return spec
    cls = TASKS.get(spec) if isinstance(spec, str) else None
    if cls is None:
        raise ValueError(
            f"ExploreConfig.task: unknown task {spec!r}; choose one of {sorted(TASKS)} or pass a Task"
        )
    try:
        return cls.from_config(config, **dict(kwargs or {}))
    except TypeError as exc:
        raise ValueError(f"ExploreConfig.task_kwargs: invalid for task {spec!r} ({exc})") from exc
