"""The learned streaming mapper: GPOcc / GPOcc++ + the incremental Gaussian memory, behind the env's protocol.

Per env step (``update(frames)``), the frames of the rig's cameras form one multi-view batch and
successive steps are streamed through the model's key/value cache (temporal fusion, sec:ccmif).
The model returns pruned Gaussians in the world frame; each frame's set is fused into the
:class:`~perception.memory.GaussianMemory` (sec:online). ``occupancy(region)`` splats the memory on
the region (sec:gs2occ).

Free-space carving (``free_space_carving``, off by default; not in the paper, training-free): before
a frame's Gaussians are fused, the memory Gaussians whose means that frame saw as free space - more
than ``carving_margin`` in front of its predicted surfaces (:func:`~perception.mapping.frustum.
in_free_space`) - are removed. The paper's memory only adds and fuses, so a Gaussian once placed in
front of a surface (a depth error, a volumetric guess later seen through) stays for the whole
episode, and the embodied protocol scores exactly that free space.

``observed(region)``: a voxel is observed when some frame saw it - its centre projects into the
image with z > 0 and lies no farther along the ray than the predicted surface + ``observed_margin``
(:mod:`perception.mapping.frustum`, accumulated on the scene grid) - or when it holds the mean of
a memory Gaussian. On a region other than the scene grid, the frustum evidence is looked up at the
scene-grid voxel containing each region voxel's centre (False outside the scene grid).

``columns(band)`` is the env's top-down fast path (``gpocc_env.envs.observations.egocentric_map``):
the "occupied in the height band" raster comes from :class:`~perception.mapping.columns.BandColumns`
(running field sums on the band's layers: per step only the Gaussians the memory added, fused or
removed are splatted); the "observed in some layer" raster is the frustum evidence, OR-ed into a 2D
raster in :meth:`update`, plus the columns holding a memory Gaussian's mean.

Caching: the memory changes only in :meth:`update` / :meth:`reset` / :meth:`close`, which clear
the query cache; until then a repeated ``occupancy`` / ``labels`` / ``observed`` / ``columns``
call with the same argument returns a copy of the stored result instead of splatting again. Code
that changes ``mapper.memory`` directly must call :meth:`invalidate`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from gpocc_env.core.config import check_known_keys
from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers.protocol import Frame
from perception.mapping.columns import BandColumns
from perception.mapping.frustum import frustum_observed_indices, in_free_space
from perception.memory import GaussianMemory, MemoryConfig
from perception.models.gpocc import GPOccModel
from perception.splatting.fields import check_occupancy_threshold, labels_from_probabilities

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class GPOccMapperConfig:
    """Attributes:
    memory: Settings of the Gaussian memory (merge radius 0.02 m, 3 neighbours, gamma 0.1).
    image_size: ``(height, width)`` the frames are resized to before the model (intrinsics scaled
        alike), or None to use them as they come (each side must then suit the model: a
        multiple of 4 * fusion_pool).
    observed_margin: Metres behind the predicted surface still counted as observed.
    columns_rebuild_every: Steps between rebuilds from scratch of the running field sums behind
        :meth:`GPOccMapper.columns` (:class:`~perception.mapping.columns.BandColumns`); in between
        only the Gaussians that changed are splatted.
    free_space_carving: Remove memory Gaussians each new frame sees as free space (module docstring).
    carving_margin: Metres in front of the predicted surface a mean must lie to be carved.
    occupancy_threshold: How :meth:`GPOccMapper.labels` and :meth:`GPOccMapper.columns` decide that
        a voxel is occupied: None (default, the paper) takes the argmax of the 12 probabilities; a
        ``tau`` in (0, 1) requires ``1 - p_empty > tau`` (:func:`~perception.splatting.fields.
        labels_from_probabilities`; calibrated on the train split by
        ``benchmarks/embodied_calibration.py``). :meth:`GPOccMapper.occupancy` is the same either way.
    """

    memory: MemoryConfig = field(default_factory=MemoryConfig)
    image_size: tuple[int, int] | None = None
    observed_margin: float = 0.08
    columns_rebuild_every: int = 64
    free_space_carving: bool = False
    carving_margin: float = 0.24
    occupancy_threshold: float | None = None

    def __post_init__(self) -> None:
        if self.image_size is not None:
            size = tuple(int(s) for s in self.image_size)
            if len(size) != 2 or min(size) <= 0 or size[0] % 8 or size[1] % 8:
                raise ValueError(
                    f"GPOccMapperConfig.image_size must be (H, W), multiples of 8, got {self.image_size}"
                )
            object.__setattr__(self, "image_size", size)
        if not isinstance(self.free_space_carving, bool):
            raise ValueError(
                f"GPOccMapperConfig.free_space_carving must be a bool, got {self.free_space_carving!r}"
            )
        if not self.carving_margin >= 0:
            raise ValueError(f"GPOccMapperConfig.carving_margin must be >= 0, got {self.carving_margin}")
        check_occupancy_threshold(self.occupancy_threshold, "GPOccMapperConfig.occupancy_threshold")
        if self.observed_margin < 0:
            raise ValueError(f"GPOccMapperConfig.observed_margin must be >= 0, got {self.observed_margin}")
        if not isinstance(self.columns_rebuild_every, int) or self.columns_rebuild_every < 1:
            raise ValueError(
                "GPOccMapperConfig.columns_rebuild_every must be an int >= 1, "
                f"got {self.columns_rebuild_every!r}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GPOccMapperConfig:
        """Build from a mapping; unknown keys are errors."""
        check_known_keys(cls, d)
        kwargs = dict(d)
        if isinstance(kwargs.get("memory"), dict):
            kwargs["memory"] = MemoryConfig.from_dict(kwargs["memory"])
        return cls(**kwargs)


class GPOccMapper:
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
        self.memory = GaussianMemory(self.config.memory, device=self.device)
        self._grid: VoxelGridSpec | None = None
        self._observed = np.zeros(0, dtype=bool)  # [X*Y*Z] scene grid, frustum evidence
        self._observed_columns = np.zeros((0, 0), dtype=bool)  # [X, Y] some layer set in _observed
        self._band_columns = BandColumns(
            self.model.config.splat, self.config.columns_rebuild_every, self.config.occupancy_threshold
        )
        self._cache: dict[tuple[str, Any], Any] = {}  # query results since the memory last changed
        self.steps = 0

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
        from perception.checkpoints import load_checkpoint  # checkpoints imports the model package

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
        self._observed_columns = np.zeros(scene_grid.shape[:2], dtype=bool)
        self._band_columns.reset()
        self.memory.reset()
        self.model.reset_stream()
        self.invalidate()
        self.steps = 0

    def update(self, frames: Sequence[Frame]) -> None:
        """Run one streaming step on the rig's frames and fuse the Gaussians of each into the memory."""
        grid = self._require_grid("update")
        if len(frames) == 0:
            raise ValueError("GPOccMapper.update: no frames")
        frames = sorted(frames, key=lambda f: f.camera_index)  # a stable view order for the cache
        images, intrinsics, poses, depth, intr_objs = self._batch(frames)
        sensor = self.model.config.prior == "sensor_depth"
        with torch.inference_mode():
            out = self.model.stream_step(images, intrinsics, poses, depth if sensor else None)
        self.invalidate()
        for v, frame in enumerate(frames):
            cam_to_world = np.asarray(frame.cam_to_world, dtype=np.float64)
            range_map = out.depth[0, v].float().cpu().numpy()
            if self.config.free_space_carving and len(self.memory):
                free = in_free_space(
                    self._memory_means(), intr_objs[v], cam_to_world, range_map, self.config.carving_margin
                )
                self.memory.drop(torch.from_numpy(free))
            self.memory.update(out.gaussians_world[0][v])
            idx = frustum_observed_indices(
                grid, intr_objs[v], cam_to_world, range_map, self.config.observed_margin
            )
            self._observed[idx] = True
            self._observed_columns.reshape(-1)[idx // grid.shape[2]] = True  # flat (x, y, z) -> (x, y)
        self.steps += 1

    def occupancy(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z, 12]`` float32 probabilities of the memory splatted on ``region`` (default: the scene
        grid)."""
        return self._probabilities(region or self._require_grid("occupancy")).copy()

    def labels(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` uint8 class ids of :meth:`occupancy` on ``region`` (default: scene grid): the
        argmax, or the ``occupancy_threshold`` rule when the config sets one."""
        grid = region or self._require_grid("labels")

        def decide() -> np.ndarray:
            probs = torch.from_numpy(self._probabilities(grid))
            return labels_from_probabilities(probs, self.config.occupancy_threshold).to(torch.uint8).numpy()

        out = self._cached(("labels", grid), decide)
        return out.copy()

    def observed(self, region: VoxelGridSpec | None = None) -> np.ndarray:
        """``[X, Y, Z]`` bool evidence (see the module docstring)."""
        scene = self._require_grid("observed")
        grid = region or scene
        return self._cached(("observed", grid), lambda: self._observed_on(grid, scene)).copy()

    def columns(self, band: slice) -> tuple[np.ndarray, np.ndarray]:
        """Top-down rasters on the scene grid: ``(occupied [X, Y] bool, observed [X, Y] bool)``.

        ``occupied`` is ``np.any(self.labels()[:, :, band] > 0, axis=2)`` and ``observed`` is
        ``np.any(self.observed(), axis=2)`` (the first to the float32 rounding of the splat, see
        :mod:`perception.mapping.columns`), at the cost of splatting the Gaussians that changed
        since the last call.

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
        self._band_columns.reset()
        self._grid = None
        self._observed = np.zeros(0, dtype=bool)
        self._observed_columns = np.zeros((0, 0), dtype=bool)

    # --- internals ------------------------------------------------------------------------------------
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
            return self.memory.occupancy(grid, self.model.config.splat).float().cpu().numpy()

        return self._cached(("occupancy", grid), splat)

    def _observed_on(self, grid: VoxelGridSpec, scene: VoxelGridSpec) -> np.ndarray:  # -> [X, Y, Z] bool
        """The evidence of the module docstring on ``grid``, uncached."""
        if grid == scene:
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
        """:meth:`columns` uncached: the band raster brought up to date, and the observed columns."""
        gaussians = self.memory.gaussians
        if stop > start:
            occupied = self._band_columns.refresh(gaussians, scene, slice(start, stop))
        else:  # an empty band has no voxel with a class
            occupied = np.zeros(scene.shape[:2], dtype=bool)
        observed = self._observed_columns.copy()
        idx, inside = scene.world_to_index(gaussians.means.detach().cpu().numpy().astype(np.float64))
        observed[idx[inside, 0], idx[inside, 1]] = True  # a column holding a mean holds an observed voxel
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
