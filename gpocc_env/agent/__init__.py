"""The agent: its body and motion configs, discrete / continuous motion, collisions and start poses."""

from gpocc_env.agent.collision import NavigationGrid, build_navigation_grid, navigation_grid
from gpocc_env.agent.config import AgentConfig, MotionConfig
from gpocc_env.agent.motion import (
    Action,
    AgentPose,
    MotionCommand,
    MotionResult,
    action_table,
    apply_motion,
    command_from_continuous,
    command_from_discrete,
    wrap_angle,
)

__all__ = [
    "Action",
    "AgentConfig",
    "AgentPose",
    "MotionCommand",
    "MotionConfig",
    "MotionResult",
    "NavigationGrid",
    "action_table",
    "apply_motion",
    "build_navigation_grid",
    "command_from_continuous",
    "command_from_discrete",
    "navigation_grid",
    "wrap_angle",
]
