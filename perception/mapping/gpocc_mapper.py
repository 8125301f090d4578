"""The learned streaming mapper: GPOcc / GPOcc++ + the incremental Gaussian memory, behind the env's protocol.

Per env step (``update(frames)``), the frames of the rig's cameras form one multi-view batch and
successive steps are streamed through the model's key/value cache (temporal fusion, sec:ccmif).
The model returns pruned Gaussians in the world frame; each frame's set is fused into the
:class:`~perception.memory.GaussianMemory` (sec:online). ``occupancy(region)`` splats the memory on
the region (sec:gs2occ).

Per-ray budget (``anchors_per_ray``; None, the paper's setting, keeps all K): the model places its
K anchors of a ray consecutively (sec:ray); ``anchors_per_ray = n`` merges each run of ``K / n`` of
them into one Gaussian by moment matching (:func:`~perception.memory.fusion.merge_consecutive`)
before the memory sees the frame. The merged Gaussian covers the stretch of the ray its parts
covered, so the occupancy keeps its shape while the memory, the field and every later step handle
``n / K`` as many Gaussians (the per-step cost of the learned mapper is dominated by them). Its
occupancy threshold is calibrated with it (``benchmarks/embodied_calibration.py``). A model that
prunes (``prune_tau > 0``) runs unpruned under a budget, since the merge needs each ray's anchors in
order, and the merge leaves out the Gaussians the pruning would remove (a run with none left is
dropped): the paper's pruning, then the merge.

Culling (``cull_outside_grid``, on by default; not in the paper): a frame Gaussian whose m-sigma box
(:func:`~perception.splatting.ellipsoid.reaches_grid`) misses the scene grid grown by one voxel puts
nothing on the grid, so it is dropped before fusion. On this project's scenes 30-39 % of the memory
lay outside the grid without it (predictions through doors and windows, beyond the scene's bounds),
and every later step paid for them in the memory's fusion and budget. When the memory's budget
cells are the scene grid's voxels, they are held in its dense table (:mod:`perception.memory.
cell_table`) over the grid grown by ``DENSE_CELL_MARGIN`` (16) voxels, and culling also drops the
frame Gaussians whose means lie beyond that margin (none did in the shipped models' episodes: the
farthest mean of a kept Gaussian lay 8 voxels out).

Free-space carving (``free_space_carving``, off by default; not in the paper, training-free): before
a frame's Gaussians are fused, the memory Gaussians whose means that frame saw as free space - more
than ``carving_margin`` in front of its predicted surfaces (:func:`~perception.mapping.frustum.
in_free_space`) - are removed. The paper's memory only adds and fuses, so a Gaussian once placed in
front of a surface (a depth error, a volumetric guess later seen through) stays for the whole
episode, and the embodied protocol scores exactly that free space.

Keyframes (``keyframe_translation``, ``keyframe_rotation_deg``; both 0 by default: every step, as the
paper streams its frames; not in the paper): a step is integrated - model, memory, field, frustum
evidence - only when some camera of the rig has moved at least ``keyframe_translation`` metres or
turned at least ``keyframe_rotation_deg`` since the last integrated step (the first step after
:meth:`reset` always is); on the other steps :meth:`update` leaves the map as it is. Consecutive env
steps see mostly the same view (0.25 m forward or a 30 deg turn with a 90 deg field of view; a
blocked step sees the same one), and the model is trained and evaluated on every 6th frame of a walk
(:mod:`perception.data.walk`, the embodied protocol), so integrating keyframes only is what keyframe
SLAM does: the map lags by at most the skipped steps, and the mapper's cost per env step falls with
the share of keyframes (:attr:`GPOccMapper.keyframes` counts them). ``keyframe_every = k``
replaces the motion rule by a fixed schedule, every ``k``-th step since :meth:`reset`: workers of a
synchronous vector env then pay their keyframes on the same steps instead of waiting on each other's.

Occupancy (``occupancy_field``): ``"incremental"`` (default) keeps the memory's field on the scene
grid as running sums updated by the memory's changes (:class:`~perception.mapping.field.
OccupancyField`, ellipsoid cut-off splat): per step only the Gaussians the memory added, fused or
removed are splatted, and ``labels`` / ``occupancy`` / ``observed`` / ``columns`` on the scene grid
read the running field. ``"splat"`` is the reference: every query splats the whole memory from
scratch with the model's own (cube cut-off) splat, as in the paper's evaluation. The two differ only
by the cut-off (pairs beyond ``m`` sigma inside the cube; each ``g < exp(-m^2 / 2)``, see
:mod:`perception.splatting.ellipsoid`). On a region other than the scene grid (the local
``occupancy`` observation) the cropped memory is splatted on that region, with the same cut-off as
the mode.

``observed(region)``: a voxel is observed when some frame saw it - its centre projects into the
image with z > 0 and lies no farther along the ray than the predicted surface + ``observed_margin``
(:mod:`perception.mapping.frustum`, accumulated on the scene grid) - or when it holds the mean of
a memory Gaussian. On a region other than the scene grid, the frustum evidence is looked up at the
scene-grid voxel containing each region voxel's centre (False outside the scene grid).

``columns(band)`` is the env's top-down fast path (``gpocc_env.envs.observations.egocentric_map``):
``np.any(labels()[:, :, band] > 0, axis=2)`` and ``np.any(observed(), axis=2)``.

Caching: the memory changes only in :meth:`update` / :meth:`reset` / :meth:`close`, which clear
the query cache; until then a repeated ``occupancy`` / ``labels`` / ``observed`` / ``columns``
call with the same argument returns a copy of the stored result instead of computing it again. Code
that changes ``mapper.memory`` directly must call :meth:`invalidate` (and, in the incremental mode,
:meth:`resync`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.base import MapperBase
from gpocc_env.mappers.protocol import Frame
from perception.checkpoints import load_checkpoint
from perception.mapping.config import GPOccMapperConfig
from perception.mapping.field import OccupancyField
from perception.mapping.frustum import frustum_observed_indices, in_free_space
from perception.memory import GaussianMemory
from perception.memory.fusion import merge_consecutive
from perception.models.gpocc import GPOccModel
from perception.splatting.ellipsoid import ellipsoid_fields, reaches_grid
from perception.splatting.fields import (
    compose_probabilities,
    labels_from_probabilities,
)

logger = logging.getLogger(__name__)

# Voxels around the scene grid whose cells the memory indexes densely (culling): a frame Gaussian
# whose mean lies farther out reaches the grid only with a box over 16 voxels (1.28 m at 0.08 m);
# none of the shipped models' frames on the apartment had a mean more than 8 voxels out
DENSE_CELL_MARGIN: int = 16


class GPOccMapper(MapperBase):
    """Implements :class:`gpocc_env.mappers.protocol.Mapper` with a GPOcc / GPOcc++ model.

    Args:
        model: The model (put in eval mode; its stream is reset on :meth:`reset`).
        config: Mapper settings.
        device: Where the model and the memory run.
    """

    needs_labels: bool = False  # the env need not render label images for this mapper

    def __init__(
        self, model: GPOccModel, config: GPOccMapperConfig | None = None, device: str | torch.device = "cpu"
    ) -> None:
        self.config = config or GPOccMapperConfig()
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self._ray_group = self._check_ray_budget()
        self._merge_prune_tau = 0.0
        if self._ray_group > 1 and self.model.config.prune_tau > 0:
            # The merge needs each ray's K anchors in order, which the model's pruning breaks: the
            # model runs unpruned and the merge drops the same Gaussians (a < tau, sec:gs2occ).
            self._merge_prune_tau = self.model.config.prune_tau
            self.model = self.model.with_prune_tau(0.0)
        self.incremental = self.config.occupancy_field == "incremental"
        self.memory = GaussianMemory(self.config.memory, device=self.device, track_changes=self.incremental)
        self._grid: VoxelGridSpec | None = None
        self._observed = np.zeros(0, dtype=bool)  # [X*Y*Z] scene grid, frustum evidence
        m = self.config.splat_radius_sigmas
        splat = self.model.config.splat
        self.splat = splat if m is None else dataclasses.replace(splat, radius_sigmas=float(m))
        self.field = OccupancyField(self.splat, self.config.occupancy_threshold)
        self._cache: dict[tuple[str, Any], Any] = {}  # query results since the memory last changed
        self._key_poses: list[np.ndarray] | None = None  # [4, 4] cam-to-world per camera, last keyframe
        self.steps = 0  # update() calls since reset
        self.keyframes = 0  # of them, those integrated (module docstring)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        device: str | torch.device = "cpu",
        config: GPOccMapperConfig | None = None,
        **kwargs: Any,
    ) -> GPOccMapper:
        """A mapper running the model saved at ``path`` (:func:`perception.checkpoints.save_checkpoint`).

        The settings start from the checkpoint's ``mapper_defaults`` (those calibrated for its
        weights, e.g. the occupancy threshold); keyword arguments override them one by one, and a
        ``config`` replaces them all.

        Args:
            path: Checkpoint file.
            device: "cpu" or a CUDA device.
            config: Mapper settings; or give its fields as keyword arguments (``image_size=(128, 128)``).
        """
        if config is not None and kwargs:
            raise ValueError(
                "GPOccMapper.from_checkpoint: pass either config or its fields as keywords, not both"
            )
        loaded = load_checkpoint(path, device=device)
        if config is None:
            config = GPOccMapperConfig.from_dict({**loaded.mapper_defaults, **kwargs})
            if loaded.mapper_defaults:
                logger.info("%s: mapper settings calibrated for it: %s", path, loaded.mapper_defaults)
        return cls(loaded.model, config, device)

    # --- protocol -----------------------------------------------------------------------------------
    def reset(self, scene_grid: VoxelGridSpec) -> None:
        """Start an episode on ``scene_grid``: empty memory, empty cache, nothing observed."""
        self._grid = scene_grid
        self._observed = np.zeros(scene_grid.num_voxels, dtype=bool)
        self.memory.reset(*self._budget_cells(scene_grid))
        self.field.reset(scene_grid)
        self.model.reset_stream()
        self.invalidate()
        self._key_poses = None
        self.steps = 0
        self.keyframes = 0

    def update(self, frames: Sequence[Frame]) -> None:
        """Run one streaming step on the rig's frames and fuse the Gaussians of each into the memory."""
        grid = self._require_grid("update")
        if len(frames) == 0:
            raise ValueError("GPOccMapper.update: no frames")
        frames = sorted(frames, key=lambda f: f.camera_index)  # a stable view order for the cache
        self.steps += 1
        if not self._is_keyframe(frames):
            return
        self.keyframes += 1
        images, intrinsics, poses, depth, intr_objs = self._batch(frames)
        sensor = self.model.config.prior == "sensor_depth"
        splat = self.splat
        with torch.inference_mode():
            out = self.model.stream_step(
                images, intrinsics, poses, depth if sensor else None, window=self.config.stream_window
            )
        self.invalidate()
        for v, frame in enumerate(frames):
            cam_to_world = np.asarray(frame.cam_to_world, dtype=np.float64)
            range_map = out.depth[0, v].float().cpu().numpy()
            if self.config.free_space_carving and len(self.memory):
                free = in_free_space(
                    self._memory_means(), intr_objs[v], cam_to_world, range_map, self.config.carving_margin
                )
                self.memory.drop(torch.from_numpy(free))
            frame_gaussians = out.gaussians_world[0][v]
            if self._ray_group > 1:
                keep = frame_gaussians.opacities >= self._merge_prune_tau if self._merge_prune_tau else None
                frame_gaussians = merge_consecutive(frame_gaussians, self._ray_group, keep)
            if self.config.cull_outside_grid:  # one voxel of margin: the merge radius is smaller
                keep = reaches_grid(frame_gaussians, grid, splat, 1)
                frame_gaussians = frame_gaussians[keep & self.memory.in_cell_box(frame_gaussians.means)]
            self.memory.update(frame_gaussians)
            idx = frustum_observed_indices(  # the evidence only grows: test the voxels not yet observed
                grid,
                intr_objs[v],
                cam_to_world,
                range_map,
                self.config.observed_margin,
                skip=self._observed.reshape(grid.shape),
            )
            self._observed[idx] = True
        if self.incremental:
            self.field.update(*self.memory.take_changes())

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z, 12]`` float32 probabilities of the memory splatted on ``region`` (default: the scene
        grid)."""
        return self._probabilities(region or self._require_grid("occupancy")).copy()

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids of :meth:`occupancy` on ``region`` (default: scene grid): the
        argmax, or the ``occupancy_threshold`` rule when the config sets one."""
        grid = region or self._require_grid("labels")
        return self._cached(("labels", grid), lambda: self._labels_on(grid)).copy()

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool evidence (see the module docstring)."""
        scene = self._require_grid("observed")
        grid = region or scene
        return self._cached(("observed", grid), lambda: self._observed_on(grid, scene)).copy()

    def columns(self, band: slice) -> tuple[np.ndarray, np.ndarray]:
        """Top-down rasters on the scene grid: ``(occupied [X, Y] bool, observed [X, Y] bool)``.

        ``occupied`` is ``np.any(self.labels()[:, :, band] > 0, axis=2)`` and ``observed`` is
        ``np.any(self.observed(), axis=2)``.

        Args:
            band: z-layers of the scene grid, a ``slice`` with step 1 (clipped to the grid as NumPy
                indexing clips it).
        """
        scene = self._require_grid("columns")
        if not isinstance(band, slice) or band.step not in (None, 1):
            raise ValueError(
                f"GPOccMapper.columns: band must be a slice of z-layers with step 1, got {band!r}"
            )
        start, stop, _ = band.indices(scene.shape[2])
        occupied, observed = self._cached(
            ("columns", (start, stop)), lambda: self._columns_on(scene, start, stop)
        )
        return occupied.copy(), observed.copy()

    def invalidate(self) -> None:
        """Drop the cached query results (update / reset / close do; call it after changing
        ``self.memory`` by hand)."""
        self._cache.clear()

    def close(self) -> None:
        """Drop the cache and the memory; :meth:`reset` starts again."""
        self.model.reset_stream()
        self.memory.reset()
        self.invalidate()
        self.field = OccupancyField(self.splat, self.config.occupancy_threshold)
        self._grid = None
        self._observed = np.zeros(0, dtype=bool)

    def resync(self) -> None:
        """Rebuild the running field from the whole memory (after changing ``self.memory`` by hand)."""
        self._require_grid("resync")
        self.invalidate()
        if self.incremental:
            self.memory.take_changes()  # the whole memory is read below: its journal is spent
            self.field.rebuild(self.memory.gaussians)

    # --- internals ------------------------------------------------------------------------------------
    def _budget_cells(self, grid: VoxelGridSpec) -> tuple[np.ndarray | None, tuple[int, int, int] | None]:
        """The memory's budget cells: ``(origin, box)`` for :meth:`GaussianMemory.reset`.

        When the scene grid's voxels can be the budget cells (same size, axis-aligned), the cells are
        the grid grown by :data:`DENSE_CELL_MARGIN` voxels on every side, in the memory's dense
        table (culling then also drops the frame Gaussians whose means lie beyond that margin);
        otherwise the world lattice and the cell hashes.
        """
        aligned = np.allclose(grid.rotation, np.eye(3))
        if aligned and math.isclose(grid.voxel_size, self.config.memory.cell_size, rel_tol=1e-9):
            memory = self.config.memory
            dense = memory.mode == "bounded" and memory.cell_size >= 2.0 * memory.merge_radius
            if not (self.config.cull_outside_grid and dense):  # the table serves the search too
                return grid.origin, None
            m = DENSE_CELL_MARGIN
            box = tuple(int(n) + 2 * m for n in grid.shape)
            return grid.origin - m * grid.voxel_size, box
        logger.info("memory budget cells stay on the world lattice (scene grid %s)", grid)
        return None, None

    def _is_keyframe(self, frames: Sequence[Frame]) -> bool:
        """Whether this step is integrated (module docstring); remembers the poses of a keyframe."""
        poses = [np.asarray(f.cam_to_world, dtype=np.float64) for f in frames]
        c = self.config
        last = self._key_poses
        if c.keyframe_every:  # by the step's index since reset (self.steps counts this step already)
            key = (self.steps - 1) % c.keyframe_every == 0
        else:
            key = (
                last is None
                or len(last) != len(poses)
                or (c.keyframe_translation == 0 and c.keyframe_rotation_deg == 0)
            )
        if not key and not c.keyframe_every:
            assert last is not None
            for old, new in zip(last, poses, strict=True):
                moved = float(np.linalg.norm(new[:3, 3] - old[:3, 3]))
                cos = (float(np.trace(old[:3, :3].T @ new[:3, :3])) - 1.0) / 2.0
                turned = math.degrees(math.acos(min(1.0, max(-1.0, cos))))
                if moved >= c.keyframe_translation > 0 or turned >= c.keyframe_rotation_deg > 0:
                    key = True
                    break
        if key:
            self._key_poses = poses
        return key

    def _check_ray_budget(self) -> int:
        """Anchors merged into each kept one (1: all kept); checks the model can be budgeted per ray."""
        n = self.config.anchors_per_ray
        k = self.model.config.num_anchors
        if n is None or n == k:
            return 1
        if k % n:
            raise ValueError(
                f"GPOccMapperConfig.anchors_per_ray={n} must divide the model's num_anchors (K = {k})"
            )
        return k // n

    def _require_grid(self, what: str) -> VoxelGridSpec:
        if self._grid is None:
            raise RuntimeError(f"GPOccMapper.{what}: call reset(scene_grid) first")
        return self._grid

    def _cached(self, key: tuple[str, Any], compute: Callable[[], Any]) -> Any:
        """``compute()``, stored under ``key`` until the memory next changes (the caller copies it out)."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    def _probabilities(self, grid: VoxelGridSpec) -> np.ndarray:  # -> [X, Y, Z, 12] float32, cached
        def splat() -> np.ndarray:
            config = self.splat
            if not self.incremental:
                return self.memory.occupancy(grid, config).float().cpu().numpy()
            if grid == self._grid:
                return self.field.probabilities().numpy()
            crop = self.memory.crop(grid, config)
            return compose_probabilities(
                ellipsoid_fields(crop, grid, config).float(), grid.shape, config.eps
            ).numpy()

        return self._cached(("occupancy", grid), splat)

    def _labels_on(self, grid: VoxelGridSpec) -> np.ndarray:  # -> [X, Y, Z] uint8, uncached
        if self.incremental and grid == self._grid:
            return self.field.labels.reshape(grid.shape).copy()
        probs = torch.from_numpy(self._probabilities(grid))
        return labels_from_probabilities(probs, self.config.occupancy_threshold).to(torch.uint8).numpy()

    def _observed_on(self, grid: VoxelGridSpec, scene: VoxelGridSpec) -> np.ndarray:  # -> [X, Y, Z] bool
        """The evidence of the module docstring on ``grid``, uncached."""
        if grid == scene:
            if self.incremental:  # the field counts the means per voxel: no pass over the memory
                return (self._observed | (self.field.mean_counts > 0)).reshape(scene.shape)
            out = self._observed.reshape(scene.shape).copy()
        else:
            idx, inside = scene.world_to_index(grid.centers().reshape(-1, 3))
            flat = np.zeros(grid.num_voxels, dtype=bool)
            flat[inside] = self._observed[np.ravel_multi_index(idx[inside].T, scene.shape)]
            out = flat.reshape(grid.shape)
        idx, inside = grid.world_to_index(self._memory_means())
        out[tuple(idx[inside].T)] = True
        return out

    def _columns_on(
        self, scene: VoxelGridSpec, start: int, stop: int
    ) -> tuple[np.ndarray, np.ndarray]:  # -> ([X, Y] bool, [X, Y] bool)
        """:meth:`columns` uncached, from the labels and the observed evidence on the scene grid."""
        occupied = np.any(
            self._cached(("labels", scene), lambda: self._labels_on(scene))[:, :, start:stop] > 0, axis=2
        )
        observed = np.any(self._cached(("observed", scene), lambda: self._observed_on(scene, scene)), axis=2)
        return occupied, observed

    def _memory_means(self) -> np.ndarray:  # -> [N, 3] float64 world
        return self.memory.means.detach().cpu().numpy().astype(np.float64)

    def _batch(self, frames: Sequence[Frame]):
        """Frames -> model tensors ``[1, V, ...]`` (resized when ``image_size`` is set) and intrinsics objects."""
        size = self.config.image_size
        images, Ks, poses, depths, intrs = [], [], [], [], []
        for f in frames:
            rgb = np.asarray(f.rgb)
            if rgb.ndim != 3 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
                raise ValueError(
                    f"GPOccMapper: Frame.rgb must be [H, W, 3] uint8, got {rgb.shape} {rgb.dtype}"
                )
            img = torch.from_numpy(rgb).permute(2, 0, 1).float().div(255.0)
            dep = torch.from_numpy(np.asarray(f.depth, dtype=np.float32))
            intr = f.intrinsics
            if size is not None and (intr.height, intr.width) != size:
                img = F.interpolate(
                    img[None], size=size, mode="bilinear", align_corners=False, antialias=True
                )[0]
                dep = F.interpolate(dep[None, None], size=size, mode="nearest")[0, 0]
                intr = type(intr)(
                    intr.fx * size[1] / intr.width,
                    intr.fy * size[0] / intr.height,
                    intr.cx * size[1] / intr.width,
                    intr.cy * size[0] / intr.height,
                    size[1],
                    size[0],
                )
            images.append(img)
            depths.append(dep)
            Ks.append(torch.tensor(intr.matrix, dtype=torch.float32))
            poses.append(torch.tensor(np.asarray(f.cam_to_world), dtype=torch.float32))
            intrs.append(intr)
        shapes = {tuple(i.shape) for i in images}
        if len(shapes) != 1:
            raise ValueError(f"GPOccMapper: the rig's frames differ in size {sorted(shapes)}; set image_size")
        stack = lambda xs: torch.stack(xs)[None].to(self.device)  # noqa: E731
        return stack(images), stack(Ks), stack(poses), stack(depths), intrs
