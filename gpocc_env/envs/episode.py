"""The exploration env's state: per scene (:class:`SceneState`) and per episode (:class:`Episode`).

Both are built whole, so that nothing in them is ever None: a :class:`SceneState` when a reset brings
a scene the env has not set up, an :class:`Episode` at every reset (docs/architecture.md, "One step").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gpocc_env.agent.collision import NavigationGrid
from gpocc_env.agent.motion import AgentPose
from gpocc_env.core.frame import Frame
from gpocc_env.envs.coverage import CoverageTracker
from gpocc_env.envs.observations import TrajectoryRaster
from gpocc_env.envs.scene_source import SceneGroundTruth
from gpocc_env.metrics.running import RunningConfusion
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels.trace import VoxelTrace

if TYPE_CHECKING:
    from gpocc_env.render import SceneRenderer


@dataclass(eq=False)
class SceneState:
    """What the env builds once per scene.

    Attributes:
        scene: The scene.
        ground_truth: Its voxel ground truth on the scene grid.
        navigation: Its navigable floor for the agent's body.
        renderer: Its renderer (owns the GL trace, when there is one).
        coverage: Its explored-floor raster.
        trace: The frame trace every frame of an episode goes through once (:mod:`gpocc_env.voxels.trace`).
        mapper_shares_trace: Whether the mapper reads its map from ``trace`` (the oracle, by default).
        band: Voxel layers of the agent's height band (obstacles of the ``map`` observation).
        scored_observed: The mapper's running scores on the voxels observed so far (embodied protocol).
        scored_scene: The mapper's running scores on the whole scene grid (occupancy reward, ``scene_iou``).
    """

    scene: SemanticScene
    ground_truth: SceneGroundTruth
    navigation: NavigationGrid
    renderer: SceneRenderer
    coverage: CoverageTracker
    trace: VoxelTrace
    mapper_shares_trace: bool
    band: slice
    scored_observed: RunningConfusion
    scored_scene: RunningConfusion


@dataclass(eq=False)
class Episode:
    """What the env builds at every reset.

    Attributes:
        world: The scene's state.
        start: The start pose (the frame of the ``pose`` observation).
        pose: The agent's pose now.
        trajectory: The cells the agent's centre has passed through.
        frames: The frames of the latest step (one per rig camera).
        steps: Steps taken.
        collisions: Steps whose motion was blocked.
    """

    world: SceneState
    start: AgentPose
    pose: AgentPose
    trajectory: TrajectoryRaster
    frames: list[Frame] = field(default_factory=list)
    steps: int = 0
    collisions: int = 0
