"""The one forward-until-blocked walker: its three settings behave as their users need."""

from __future__ import annotations

import numpy as np
import pytest

from gpocc_env.agent import Action
from gpocc_env.agent.walker import ForwardUntilBlocked, WalkerConfig

TURNS = (Action.TURN_LEFT, Action.TURN_RIGHT)


def _turn_run(walker: ForwardUntilBlocked) -> list[Action]:
    """The actions after one block, up to and including the next forward step."""
    actions = [walker.act(True)]
    while actions[-1] != Action.MOVE_FORWARD:
        actions.append(walker.act(False))
    return actions


@pytest.mark.parametrize("config", [WalkerConfig.bump_and_turn(), WalkerConfig.demo(wander_every=0)])
def test_after_a_block_it_turns_min_to_max_steps_one_way_then_goes_forward(config):
    walker = ForwardUntilBlocked(config, np.random.default_rng(0))
    counts, sides = set(), set()
    for _ in range(200):
        assert walker.act(False) == Action.MOVE_FORWARD  # open floor, no random turns in these settings
        run = _turn_run(walker)
        turns = run[:-1]
        assert len(set(turns)) == 1 and turns[0] in TURNS
        counts.add(len(turns))
        sides.add(turns[0])
    assert counts == set(range(config.min_turns, config.max_turns + 1)) and sides == set(TURNS)


def test_the_demo_walker_turns_towards_the_deeper_half_and_wanders():
    depth = np.ones((8, 8, 1), dtype=np.float32)
    depth[:, :4] = 5.0  # open space on the left
    walker = ForwardUntilBlocked(WalkerConfig.demo(wander_every=0), np.random.default_rng(1))
    for _ in range(20):
        assert set(_turn_run_with_depth(walker, depth)) == {Action.TURN_LEFT}
    walker = ForwardUntilBlocked(WalkerConfig.demo(wander_every=5), np.random.default_rng(1))
    actions = [walker.act(False) for _ in range(5)]
    assert actions[:4] == [Action.MOVE_FORWARD] * 4 and actions[4] in TURNS  # the 5th step wanders


def _turn_run_with_depth(walker: ForwardUntilBlocked, depth: np.ndarray) -> list[Action]:
    actions = [walker.act(True, depth)]
    while walker.turns_left:
        actions.append(walker.act(False, depth))
    return actions


def test_the_data_set_walker_keeps_its_last_side_half_of_the_time_and_turns_at_random():
    walker = ForwardUntilBlocked(WalkerConfig.data_set(random_turn_prob=0.0), np.random.default_rng(2))
    kept = 0
    for _ in range(400):
        before = walker.turn
        kept += _turn_run(walker)[0] == before
    assert 0.65 < kept / 400 < 0.85  # kept half of the time, plus a random draw of the same side
    walker = ForwardUntilBlocked(WalkerConfig.data_set(random_turn_prob=1.0), np.random.default_rng(3))
    assert all(walker.act(False) in TURNS for _ in range(20))


def test_the_walk_is_a_function_of_the_seed():
    def walk(seed: int) -> list[int]:
        w = ForwardUntilBlocked(WalkerConfig.data_set(), np.random.default_rng(seed))
        return [int(w.act(i % 7 == 0)) for i in range(100)]

    assert walk(4) == walk(4) and walk(4) != walk(5)


def test_bad_settings_are_errors():
    with pytest.raises(ValueError, match="min_turns <= max_turns"):
        WalkerConfig(min_turns=3, max_turns=2)
    with pytest.raises(ValueError, match="turn_side"):
        WalkerConfig(turn_side="up")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="random_turn_prob"):
        WalkerConfig(random_turn_prob=1.5)
