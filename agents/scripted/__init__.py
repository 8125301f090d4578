"""Scripted exploration agents: random walk, forward-until-blocked-then-turn, frontier, waypoint replay."""

from agents.scripted.base import FORWARD, TURN_LEFT, TURN_RIGHT, MotionModel, ScriptedAgent
from agents.scripted.forward_turn import ForwardTurnAgent, ForwardTurnConfig
from agents.scripted.frontier import FrontierAgent, FrontierConfig
from agents.scripted.random_walk import RandomWalkAgent, RandomWalkConfig
from agents.scripted.registry import SCRIPTED_AGENT_NAMES, make_agent
from agents.scripted.vector import VectorAgents
from agents.scripted.waypoint_replay import WaypointReplayAgent, WaypointReplayConfig, poses_from_cam_to_world

__all__ = [
    "FORWARD",
    "SCRIPTED_AGENT_NAMES",
    "TURN_LEFT",
    "TURN_RIGHT",
    "ForwardTurnAgent",
    "ForwardTurnConfig",
    "FrontierAgent",
    "FrontierConfig",
    "MotionModel",
    "RandomWalkAgent",
    "RandomWalkConfig",
    "ScriptedAgent",
    "VectorAgents",
    "WaypointReplayAgent",
    "WaypointReplayConfig",
    "make_agent",
    "poses_from_cam_to_world",
]
