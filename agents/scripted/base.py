"""The scripted-agent protocol: ``reset(seed)``, ``act(observation, info) -> action``.

Agents see only what the env returns (the observation ``Dict`` and the step ``info``), never the env
object, so the same agent runs on any of our env ids, inside wrappers and in vector envs
(:mod:`agents.scripted.vector`). The discrete actions they emit are the first three entries of the
env's action table, which every discrete table starts with (``gpocc_env.agent.motion.action_table``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from gpocc_env.agent.motion import Action
from gpocc_env.core.config import StrictConfig

FORWARD = int(Action.MOVE_FORWARD)
TURN_LEFT = int(Action.TURN_LEFT)
TURN_RIGHT = int(Action.TURN_RIGHT)
Observation = Mapping[str, np.ndarray]


@dataclass(frozen=True)
class MotionModel(StrictConfig):
    """What an agent assumes about the env's discrete motion (the env's ``MotionConfig`` defaults).

    Attributes:
        forward_m: Distance of one ``move_forward``, metres.
        turn_deg: Angle of one turn, degrees.
    """

    forward_m: float = 0.25
    turn_deg: float = 30.0

    def __post_init__(self) -> None:
        if not (self.forward_m > 0 and 0 < self.turn_deg <= 180):
            raise ValueError(
                f"MotionModel: need forward_m > 0 and turn_deg in (0, 180], got {self.forward_m}, {self.turn_deg}"
            )

    @property
    def turn_rad(self) -> float:
        return math.radians(self.turn_deg)


def steer_towards(heading_error: float, turn_rad: float) -> int:
    """Forward when the target bearing is within half a turn of the heading, else the turn towards it.

    Args:
        heading_error: Bearing of the target minus the agent's yaw, radians, CCW, wrapped to [-pi, pi).
        turn_rad: The env's turn step, radians.
    """
    if abs(heading_error) <= 0.5 * turn_rad + 1e-6:
        return FORWARD
    return TURN_LEFT if heading_error > 0 else TURN_RIGHT


class ScriptedAgent(ABC):
    """Base of the scripted agents: a seeded generator and the two-method protocol.

    Args:
        seed: Seeds the agent's own randomness (the env's is separate).
    """

    name: ClassVar[str] = "scripted"

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; with ``seed`` the agent's randomness restarts from it."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    @abstractmethod
    def act(self, observation: Observation, info: Mapping[str, Any]) -> int:
        """The action for the current observation (and the info of the step that produced it)."""

    def reset_options(self) -> dict[str, Any] | None:
        """Options this agent needs in ``env.reset`` (e.g. a start pose), or None."""
        return None


def require_keys(agent: str, observation: Observation, keys: tuple[str, ...]) -> None:
    """Raise a clear error when the env does not return the observation keys an agent needs."""
    missing = [k for k in keys if k not in observation]
    if missing:
        raise KeyError(
            f"{agent} needs observation key(s) {missing}, the env returns {sorted(observation)}; "
            f"make the env with observation={{'keys': (..., {', '.join(repr(k) for k in missing)})}} and a mapper"
        )
