"""Scripted agents by name (what the evaluation CLI and the benchmarks accept)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from agents.scripted.base import ScriptedAgent
from agents.scripted.forward_turn import ForwardTurnAgent
from agents.scripted.frontier import FrontierAgent
from agents.scripted.random_walk import RandomWalkAgent

AGENT_FACTORIES: dict[str, Callable[..., ScriptedAgent]] = {
    "random": RandomWalkAgent,
    "forward_turn": ForwardTurnAgent,
    "frontier": FrontierAgent,
}
SCRIPTED_AGENT_NAMES: tuple[str, ...] = tuple(AGENT_FACTORIES)


def make_agent(name: str, seed: int | None = None, **kwargs: Any) -> ScriptedAgent:
    """A scripted agent by name (``random``, ``forward_turn``, ``frontier``); kwargs go to its constructor.

    Waypoint replay needs its poses, so it is built directly (:class:`~agents.scripted.WaypointReplayAgent`).
    """
    if name not in AGENT_FACTORIES:
        raise ValueError(f"unknown scripted agent {name!r}; choose one of {list(SCRIPTED_AGENT_NAMES)}")
    return AGENT_FACTORIES[name](seed=seed, **kwargs)
