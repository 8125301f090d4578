"""The one forward-until-blocked walker: go forward; when a forward move is blocked, turn a few steps.

Three users drive it, each with its own :class:`WalkerConfig` (named constructors below) and each
with the env's own motion and collisions (:func:`gpocc_env.agent.apply_motion` over the scene's
:class:`~gpocc_env.agent.NavigationGrid`), so the walker only decides the actions:

- the data sets' walk (``perception.data.walk.scripted_walk``, :meth:`WalkerConfig.data_set`):
  2-5 turn steps after a block, half of the time the same way as the last turn, and a random
  single turn on open floor with probability 0.15, so that the 30 frames of a sequence see the
  room from several headings (EmbodiedOcc-ScanNet's sequences sweep a room the same way);
- the scripted agent ``agents.scripted.forward_turn.ForwardTurnAgent`` (:meth:`WalkerConfig.bump_and_turn`):
  1-6 turn steps in a random direction;
- the README's demo (``gpocc_env.cli.demo``, :meth:`WalkerConfig.demo`): 2-5 turn steps towards the
  deeper half of the depth image, and 1-3 random turn steps every 30 steps so that it leaves rooms it
  would otherwise circle in.

The order of the random draws is part of each walk (the data sets on disk and the seeded agent
episodes depend on it): the ``"keep_or_random"`` side rule draws the side before the number of turn
steps (and an initial side at :meth:`ForwardUntilBlocked.reset`), the other rules the number first.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from gpocc_env.agent.motion import Action
from gpocc_env.core.config import StrictConfig, is_int

TurnSide = Literal["random", "keep_or_random", "deeper_half"]


@dataclass(frozen=True)
class WalkerConfig(StrictConfig):
    """How the walker turns.

    Attributes:
        min_turns: Fewest turn steps after a blocked forward move.
        max_turns: Most turn steps after a blocked forward move.
        turn_side: Direction of those turns: ``"random"`` (left or right, even odds),
            ``"keep_or_random"`` (the last direction half of the time, else random) or
            ``"deeper_half"`` (towards the half of the depth image with the larger mean depth;
            random when no depth is given).
        random_turn_prob: Chance, on each step on open floor, of one random turn step (0: never).
        wander_every: Every this many steps on open floor, 1-3 random turn steps (0: never).
    """

    min_turns: int = 1
    max_turns: int = 6
    turn_side: TurnSide = "random"
    random_turn_prob: float = 0.0
    wander_every: int = 0

    def __post_init__(self) -> None:
        if not (is_int(self.min_turns) and is_int(self.max_turns)):
            raise TypeError(f"{type(self).__name__}: min_turns and max_turns must be ints")
        if not 1 <= self.min_turns <= self.max_turns:
            raise ValueError(
                f"{type(self).__name__}: need 1 <= min_turns <= max_turns, got {self.min_turns}, {self.max_turns}"
            )
        if self.turn_side not in ("random", "keep_or_random", "deeper_half"):
            raise ValueError(
                f"{type(self).__name__}.turn_side must be 'random', 'keep_or_random' or 'deeper_half', "
                f"got {self.turn_side!r}"
            )
        if not 0.0 <= self.random_turn_prob <= 1.0:
            raise ValueError(
                f"{type(self).__name__}.random_turn_prob must be in [0, 1], got {self.random_turn_prob}"
            )
        if not (is_int(self.wander_every) and self.wander_every >= 0):
            raise ValueError(
                f"{type(self).__name__}.wander_every must be an int >= 0, got {self.wander_every!r}"
            )

    @classmethod
    def data_set(cls, random_turn_prob: float = 0.15) -> WalkerConfig:
        """The walk of the data sets (``perception.data``)."""
        return cls(min_turns=2, max_turns=5, turn_side="keep_or_random", random_turn_prob=random_turn_prob)

    @classmethod
    def bump_and_turn(cls, min_turns: int = 1, max_turns: int = 6) -> WalkerConfig:
        """The classic bump-and-turn explorer (``agents.scripted.forward_turn``)."""
        return cls(min_turns=min_turns, max_turns=max_turns, turn_side="random")

    @classmethod
    def demo(cls, wander_every: int = 30) -> WalkerConfig:
        """The README demo's walker (``gpocc_env.cli.demo``)."""
        return cls(min_turns=2, max_turns=5, turn_side="deeper_half", wander_every=wander_every)


class ForwardUntilBlocked:
    """The walker (see the module docstring): :meth:`act` once per step, told whether the last
    forward move was blocked.

    Args:
        config: How it turns.
        rng: Source of its random choices (the caller's stream: see the module docstring).
    """

    def __init__(self, config: WalkerConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.reset(rng)

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new walk drawing from ``rng`` (``"keep_or_random"`` draws its first side here)."""
        self.rng = rng
        self.turns_left = 0
        self.steps = 0
        self.turn = Action.TURN_LEFT
        if self.config.turn_side == "keep_or_random":
            self.turn = self._random_side()

    def act(
        self,
        blocked: bool,
        depth: np.ndarray | None = None,  # [H, W] or [H, W, 1] metres, the last frame (for "deeper_half")
    ) -> Action:
        """The next action: a pending turn step, a new turn after a block or a wander, else forward."""
        c = self.config
        self.steps += 1
        if self.turns_left == 0 and blocked:
            if c.turn_side == "keep_or_random":  # side first: the data sets' stream order
                if self.rng.random() >= 0.5:
                    self.turn = self._random_side()
                self.turns_left = int(self.rng.integers(c.min_turns, c.max_turns + 1))
            else:
                self.turns_left = int(self.rng.integers(c.min_turns, c.max_turns + 1))
                self.turn = (
                    self._deeper_side(depth)
                    if c.turn_side == "deeper_half" and depth is not None
                    else self._random_side()
                )
        elif self.turns_left == 0 and c.wander_every and self.steps % c.wander_every == 0:
            self.turns_left = int(self.rng.integers(1, 4))
            self.turn = self._random_side()
        if self.turns_left > 0:
            self.turns_left -= 1
            return self.turn
        if c.random_turn_prob > 0 and self.rng.random() < c.random_turn_prob:
            return self._random_side()
        return Action.MOVE_FORWARD

    def _random_side(self) -> Action:
        return Action.TURN_LEFT if self.rng.random() < 0.5 else Action.TURN_RIGHT

    @staticmethod
    def _deeper_side(depth: np.ndarray) -> Action:  # depth: [H, W(, 1)] metres
        w = depth.shape[1]
        return (
            Action.TURN_LEFT if depth[:, : w // 2].mean() > depth[:, w // 2 :].mean() else Action.TURN_RIGHT
        )
