"""Random walk: an independent random action every step (the weakest baseline)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from agents.scripted.base import FORWARD, TURN_LEFT, TURN_RIGHT, Observation, ScriptedAgent
from gpocc_env.core.config import StrictConfig


@dataclass(frozen=True)
class RandomWalkConfig(StrictConfig):
    """Attributes:
    forward_prob: Probability of ``move_forward``; the rest is split evenly between the two turns.
        The default 1/3 is the uniform policy over the three motion actions.
    """

    forward_prob: float = 1.0 / 3.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.forward_prob <= 1.0:
            raise ValueError(f"RandomWalkConfig.forward_prob must be in [0, 1], got {self.forward_prob}")


class RandomWalkAgent(ScriptedAgent):
    """Draws forward / left / right with probabilities ``(p, (1-p)/2, (1-p)/2)``.

    Args:
        config: The forward probability.
        seed: Seeds the draws.
    """

    name = "random"

    def __init__(self, config: RandomWalkConfig | None = None, seed: int | None = None) -> None:
        super().__init__(seed)
        self.config = config or RandomWalkConfig()
        p = self.config.forward_prob
        self.probs = (p, (1.0 - p) / 2.0, (1.0 - p) / 2.0)

    def act(self, observation: Observation, info: Mapping[str, Any]) -> int:
        return int(self.rng.choice((FORWARD, TURN_LEFT, TURN_RIGHT), p=self.probs))
