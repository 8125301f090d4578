"""Forward until blocked, then turn: the classic bump-and-turn explorer."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from agents.scripted.base import Observation, ScriptedAgent
from gpocc_env.agent.walker import ForwardUntilBlocked, WalkerConfig
from gpocc_env.core.config import StrictConfig, is_int


@dataclass(frozen=True)
class ForwardTurnConfig(StrictConfig):
    """Attributes:
    min_turns: Fewest turn steps after a collision.
    max_turns: Most turn steps after a collision (6 x 30 deg = about-face).
    """

    min_turns: int = 1
    max_turns: int = 6

    def __post_init__(self) -> None:
        if not (is_int(self.min_turns) and is_int(self.max_turns)):
            raise TypeError("ForwardTurnConfig: min_turns and max_turns must be ints")
        if not 1 <= self.min_turns <= self.max_turns:
            raise ValueError(
                f"ForwardTurnConfig: need 1 <= min_turns <= max_turns, got {self.min_turns}, {self.max_turns}"
            )

    def walker(self) -> WalkerConfig:
        return WalkerConfig.bump_and_turn(self.min_turns, self.max_turns)


class ForwardTurnAgent(ScriptedAgent):
    """Moves forward; when ``info["collided"]`` says the last move was blocked, turns a random number
    of steps (``min_turns .. max_turns``) in a random direction, then goes forward again: the
    project's one walker, :class:`gpocc_env.agent.walker.ForwardUntilBlocked`, on the env's info.

    Args:
        config: Turn counts.
        seed: Seeds the turn draws.
    """

    name = "forward_turn"

    def __init__(self, config: ForwardTurnConfig | None = None, seed: int | None = None) -> None:
        super().__init__(seed)
        self.config = config or ForwardTurnConfig()
        self._walker = ForwardUntilBlocked(self.config.walker(), self.rng)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._walker.reset(self.rng)

    def act(self, observation: Observation, info: Mapping[str, Any]) -> int:
        return int(self._walker.act(bool(info.get("collided", False))))
