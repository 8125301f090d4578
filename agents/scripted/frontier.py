"""Frontier explorer (Yamauchi 1997): go to the nearest boundary between known-free and unknown space.

Every step the agent (1) writes the env's egocentric ``map`` into its allocentric
:class:`~agents.scripted.topdown_memory.TopDownMemory` at the observed ``pose``, (2) inflates the
obstacles by its radius plus a margin (only the radius when nothing is reachable so), (3) runs a
BFS from its cell over the free cells, (4) picks the nearest reachable frontier cluster cell and (5) steers towards a look-ahead cell of the shortest path with
turn / forward actions. Replanning every step follows the map as it grows. A blocked forward move
marks the cell ahead as an obstacle; a goal not reached within ``patience`` steps is given up.
With no frontier left it falls back to forward-until-blocked-then-turn.

Needs the observation keys ``map`` (channels ``occupied`` and ``explored``; ``[S, S, C]`` or
``[C, S, S]``, the env's ``image_layout``) and ``pose``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.scripted import grid_planning as gp
from agents.scripted.base import MotionModel, Observation, ScriptedAgent, require_keys, steer_towards
from agents.scripted.forward_turn import ForwardTurnAgent
from agents.scripted.topdown_memory import FREE, OCCUPIED, UNKNOWN, TopDownMemory
from gpocc_env.agent.motion import wrap_angle
from gpocc_env.core.config import StrictConfig


@dataclass(frozen=True)
class FrontierConfig(StrictConfig):
    """Attributes:
    map_channels: Channel names of the env's ``map`` observation, in order (the env's default).
    map_cell_m: Cell of the env's ``map``, metres (the env's ``observation.map_cell_m``).
    agent_radius_m: Obstacles are inflated by this, metres (the env's ``agent.radius``).
    safety_margin_m: Extra inflation, metres: cells are 0.1 m, so a path along the inflation's edge can
        pass closer than the radius; the margin keeps the body off walls (fewer grazing collisions).
    memory_cells: Side of the allocentric grid, cells (512 x 0.1 m = 51 m).
    lookahead_cells: The agent steers at the path cell this many moves ahead.
    min_cluster: Frontier clusters smaller than this (cells) are ignored as noise.
    min_goal_moves: Prefer goals at least this many moves away (closer ones are seen by turning).
    patience: Steps after which an unreached goal is abandoned (and its area blacklisted).
    max_goal_collisions: Blocked moves after which the goal is abandoned likewise (an obstacle the
        mapper does not show, e.g. below its height band, stands in the way).
    blacklist_radius_m: Radius of the abandoned-goal area no longer chosen as a goal.
    motion: The env's step and turn sizes.
    """

    map_channels: tuple[str, ...] = ("occupied", "explored", "trajectory")
    map_cell_m: float = 0.1
    agent_radius_m: float = 0.18
    safety_margin_m: float = 0.05
    memory_cells: int = 512
    lookahead_cells: int = 4
    min_cluster: int = 3
    min_goal_moves: int = 3
    patience: int = 60
    max_goal_collisions: int = 3
    blacklist_radius_m: float = 0.5
    motion: MotionModel = field(default_factory=MotionModel)

    def __post_init__(self) -> None:
        channels = tuple(self.map_channels)
        object.__setattr__(self, "map_channels", channels)
        missing = [c for c in ("occupied", "explored") if c not in channels]
        if missing:
            raise ValueError(
                f"FrontierConfig.map_channels {channels} lacks {missing}; the planner needs both"
            )
        if not (
            self.map_cell_m > 0
            and min(self.agent_radius_m, self.safety_margin_m, self.blacklist_radius_m) >= 0
        ):
            raise ValueError("FrontierConfig: map_cell_m must be > 0, the radii and the margin >= 0")
        for name in ("memory_cells", "lookahead_cells", "min_cluster", "patience", "max_goal_collisions"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) > 0):
                raise ValueError(f"FrontierConfig.{name} must be a positive int, got {getattr(self, name)!r}")


class FrontierAgent(ScriptedAgent):
    """See the module docstring.

    Args:
        config: Planner settings; they must match the env's map (channels, cell) and agent radius.
        seed: Seeds the fallback's turn draws.
    """

    name = "frontier"

    def __init__(self, config: FrontierConfig | None = None, seed: int | None = None) -> None:
        super().__init__(seed)
        self.config = config or FrontierConfig()
        self._fallback = ForwardTurnAgent(seed=seed)
        self.memory: TopDownMemory | None = None
        c = self.config
        full = max(1, math.ceil((c.agent_radius_m + c.safety_margin_m) / c.map_cell_m - 1e-9))
        bare = max(1, math.ceil(c.agent_radius_m / c.map_cell_m - 1e-9))
        self._inflations = (full, bare) if bare < full else (full,)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._fallback.reset(seed)
        if self.memory is not None:
            self.memory.reset()
        self._goal: tuple[int, int] | None = None
        self._goal_steps = 0
        self._goal_collisions = 0
        self._tracked: tuple[int, int] | None = None  # the goal the counters belong to
        n = self.config.memory_cells
        self._banned = np.zeros((n, n), dtype=bool)  # [N, N] abandoned-goal areas, memory grid
        self._last_action: int | None = None
        self._last_pose: np.ndarray | None = None
        self.path: list[tuple[int, int]] = []

    # --- per step -----------------------------------------------------------------------------
    def act(self, observation: Observation, info: Mapping[str, Any]) -> int:
        require_keys("FrontierAgent", observation, ("map", "pose"))
        cfg = self.config
        ego = np.asarray(observation["map"])  # [S, S, C] (or [C, S, S]) uint8 0 / 255
        if ego.ndim != 3:
            raise ValueError(f"FrontierAgent: the map observation must be 3-D, got shape {ego.shape}")
        if ego.shape[0] == ego.shape[1]:  # the map is square: channels last unless the first two differ
            ego = np.moveaxis(ego, -1, 0)  # -> [C, S, S]
        pose = np.asarray(observation["pose"], dtype=np.float64)  # [4] start frame
        if self.memory is None:
            self.memory = TopDownMemory(ego.shape[-1], cfg.map_cell_m, cfg.memory_cells, cfg.agent_radius_m)
        mem = self.memory
        if self._last_action == 0 and bool(info.get("collided", False)) and self._last_pose is not None:
            self._mark_collision(self._last_pose)
            self._goal_collisions += 1
        self._goal_steps += 1
        ch = cfg.map_channels
        mem.update(ego[ch.index("occupied")] > 0, ego[ch.index("explored")] > 0, pose)
        action = None
        for inflate in self._inflations:  # with nothing reachable, squeeze through with a thinner margin
            action = self._plan_action(pose, inflate)
            if action is not None:
                break
        if action is None:
            action = self._fallback.act(observation, info)
        self._last_action, self._last_pose = action, pose
        return action

    def _mark_collision(self, pose: np.ndarray) -> None:
        """The forward move from ``pose`` was blocked: an obstacle stands just past the agent's front."""
        reach = self.config.agent_radius_m + self.config.motion.forward_m
        ahead = pose[:2] + reach * np.array([math.cos(pose[2]), math.sin(pose[2])])
        self.memory.mark_blocked(ahead, 0.5 * self.config.motion.forward_m)  # type: ignore[union-attr]

    def _plan_action(self, pose: np.ndarray, inflate: int) -> int | None:
        """The action along the shortest path to the current (or a new) goal, obstacles grown by ``inflate`` cells."""
        mem, cfg = self.memory, self.config
        assert mem is not None
        si, sj = mem.crop(margin=inflate + 2)
        state = mem.state[si, sj]
        obstacles = (state == OCCUPIED) | mem.blocked[si, sj]
        inflated = gp.inflate(obstacles, inflate)
        free = state == FREE
        me = tuple(int(v) for v in mem.cell_of(pose[:2]) - np.array([si.start, sj.start]))
        traversable = free & ~inflated
        if not traversable[me]:
            # After a graze the inflation can cover the agent's own cell: let it walk out over free cells.
            near = np.zeros_like(free)
            r = inflate + 1
            near[max(me[0] - r, 0) : me[0] + r + 1, max(me[1] - r, 0) : me[1] + r + 1] = True
            traversable |= free & near & ~obstacles
        offset = (si.start, sj.start)
        goals = gp.frontier_cells(free, state == UNKNOWN) & ~self._banned[si, sj]
        goals = gp.keep_clusters(goals, cfg.min_cluster)
        goal = self._current_goal(goals, offset)
        if goal is not None:  # BFS only as far as the goal
            stop = np.zeros_like(goals)
            stop[goal[0] - offset[0], goal[1] - offset[1]] = True
            dist = gp.bfs_distances(traversable, me, stop)  # type: ignore[arg-type]
            if dist[goal[0] - offset[0], goal[1] - offset[1]] == gp.UNREACHED:
                goal = self._goal = None
        if goal is None:  # BFS as far as the nearest frontier at least min_goal_moves away
            dist = gp.bfs_distances(traversable, me, goals, cfg.min_goal_moves)  # type: ignore[arg-type]
            found = gp.nearest_frontier(dist, goals, 1, cfg.min_goal_moves)
            if found is None:
                return None
            goal = self._goal = (found[0] + offset[0], found[1] + offset[1])
            if goal != self._tracked:  # a goal found again (e.g. with the thinner margin) keeps its counters
                self._tracked = goal
                self._goal_steps = self._goal_collisions = 0
        local_goal = (goal[0] - si.start, goal[1] - sj.start)
        self.path = [(a + si.start, b + sj.start) for a, b in gp.path_to(dist, local_goal)]
        target = self.path[min(cfg.lookahead_cells, len(self.path) - 1)]
        if target == self.path[0]:  # at the goal: face the unknown next to it
            target = self._unknown_neighbour(goal) or target
        delta = mem.center_of(np.array(target)) - pose[:2]
        if float(np.hypot(*delta)) < 1e-6:
            return None
        bearing = math.atan2(delta[1], delta[0])
        return steer_towards(wrap_angle(bearing - pose[2]), cfg.motion.turn_rad)

    def _current_goal(self, goals: np.ndarray, offset: tuple[int, int]) -> tuple[int, int] | None:
        """The goal being pursued while it is still a frontier and patience lasts (else it is dropped)."""
        if self._goal is None:
            return None
        gi, gj = self._goal[0] - offset[0], self._goal[1] - offset[1]
        still = 0 <= gi < goals.shape[0] and 0 <= gj < goals.shape[1] and bool(goals[gi, gj])
        given_up = (
            self._goal_steps > self.config.patience
            or self._goal_collisions >= self.config.max_goal_collisions
        )
        if still and given_up:
            self._ban(self._goal)
            goals &= ~self._banned[
                offset[0] : offset[0] + goals.shape[0], offset[1] : offset[1] + goals.shape[1]
            ]
            still = False
        if not still:
            self._goal = None
        return self._goal

    def _ban(self, goal: tuple[int, int]) -> None:
        r = max(1, round(self.config.blacklist_radius_m / self.config.map_cell_m))
        lo0, lo1 = max(goal[0] - r, 0), max(goal[1] - r, 0)
        d = gp.disk(r)[lo0 - (goal[0] - r) :, lo1 - (goal[1] - r) :]
        sub = self._banned[lo0 : lo0 + d.shape[0], lo1 : lo1 + d.shape[1]]
        sub |= d[: sub.shape[0], : sub.shape[1]]

    def _unknown_neighbour(self, cell: tuple[int, int]) -> tuple[int, int] | None:
        state = self.memory.state  # type: ignore[union-attr]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            a, b = cell[0] + 2 * di, cell[1] + 2 * dj
            if 0 <= a < state.shape[0] and 0 <= b < state.shape[1] and state[a, b] == UNKNOWN:
                return (a, b)
        return None
