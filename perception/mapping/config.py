"""Settings of the learned streaming mapper (:class:`~perception.mapping.gpocc_mapper.GPOccMapper`).

Apart from the mapper so that the checkpoint module can check a checkpoint's calibrated
``mapper_defaults`` (:mod:`perception.checkpoints`) without importing the mapper, which loads its
model from a checkpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from gpocc_env.core.config import StrictConfig
from perception.memory import MemoryConfig
from perception.splatting.fields import check_occupancy_threshold

OccupancyFieldMode = Literal["incremental", "splat"]
OCCUPANCY_FIELD_MODES: tuple[str, ...] = ("incremental", "splat")


@dataclass(frozen=True)
class GPOccMapperConfig(StrictConfig):
    """Attributes:
    memory: Settings of the Gaussian memory (merge radius 0.02 m, 3 neighbours, gamma 0.1).
    image_size: ``(height, width)`` the frames are resized to before the model (intrinsics scaled
        alike), or None to use them as they come (each side must then suit the model: a
        multiple of 4 * fusion_pool).
    observed_margin: Metres behind the predicted surface still counted as observed.
    anchors_per_ray: Gaussians kept per ray (each the moment merge of ``K / n`` consecutive
        anchors; module docstring), or None for all K (the paper). Must divide K; with a model
        that prunes, the pruning is applied inside the merge (the model then runs unpruned).
    cull_outside_grid: Drop the frame Gaussians that cannot reach the scene grid before fusion
        (module docstring); False keeps every Gaussian, as the paper's memory does.
    occupancy_field: ``"incremental"`` (default): the running field of the memory's changes,
        ellipsoid cut-off; ``"splat"``: the reference, a from-scratch cube splat per query (module
        docstring).
    free_space_carving: Remove memory Gaussians each new frame sees as free space (module docstring).
    carving_margin: Metres in front of the predicted surface a mean must lie to be carved.
    stream_window: Steps of the model's temporal fusion a step attends, itself included (the key /
        value cache keeps ``stream_window - 1``, sec:ccmif), or None for the model's
        ``cache_window`` (8 for the shipped models). The global attention's cost grows with it.
    splat_radius_sigmas: The cut-off ``m`` (sigmas) of the mapper's splat - running field, culling
        and the region queries - or None for the model's own (``SplatConfig.radius_sigmas``, 3 as
        in GaussianFormer-2). A smaller ``m`` keeps ``(m / 3)^3`` of the pairs; the pairs it drops
        have ``g < exp(-m^2 / 2)``.
    keyframe_translation: Metres a camera must have moved since the last integrated step for a step
        to be integrated (a keyframe; module docstring of :mod:`perception.mapping.gpocc_mapper`).
        0 with ``keyframe_rotation_deg`` 0 (default, the paper's streaming): every step.
    keyframe_rotation_deg: Degrees a camera must have turned (the angle of its relative rotation)
        since the last integrated step; a step is a keyframe when either threshold is reached. A
        threshold of 0 takes no part (with only ``keyframe_translation`` set, turning in place
        integrates nothing); both 0 integrate every step.
    keyframe_every: 0 (default): the two thresholds above decide. ``k >= 1``: a step is a keyframe
        when its index since :meth:`~GPOccMapper.reset` is a multiple of ``k`` (the 1st, the
        ``k+1``-th, ...), whatever the camera did; the thresholds must then be 0. Synchronous
        vector-env workers whose episodes start together then integrate on the same steps, so no
        worker waits on another's keyframe (``benchmarks/bench_ppo_throughput.py``).
    occupancy_threshold: How :meth:`GPOccMapper.labels` and :meth:`GPOccMapper.columns` decide that
        a voxel is occupied: None (default, the paper) takes the argmax of the 12 probabilities; a
        ``tau`` in (0, 1) requires ``1 - p_empty > tau`` (:func:`~perception.splatting.fields.
        labels_from_probabilities`; calibrated on the train split by
        ``benchmarks/embodied_calibration.py``). :meth:`GPOccMapper.occupancy` is the same either way.
    """

    memory: MemoryConfig = field(default_factory=MemoryConfig)
    image_size: tuple[int, int] | None = None
    observed_margin: float = 0.08
    anchors_per_ray: int | None = None
    occupancy_field: OccupancyFieldMode = "incremental"
    cull_outside_grid: bool = True
    free_space_carving: bool = False
    carving_margin: float = 0.24
    stream_window: int | None = None
    splat_radius_sigmas: float | None = None
    keyframe_translation: float = 0.0
    keyframe_rotation_deg: float = 0.0
    keyframe_every: int = 0
    occupancy_threshold: float | None = None

    def __post_init__(self) -> None:
        if self.image_size is not None:
            size = tuple(int(s) for s in self.image_size)
            if len(size) != 2 or min(size) <= 0 or size[0] % 8 or size[1] % 8:
                raise ValueError(
                    f"GPOccMapperConfig.image_size must be (H, W), multiples of 8, got {self.image_size}"
                )
            object.__setattr__(self, "image_size", size)
        if not isinstance(self.cull_outside_grid, bool):
            raise ValueError(
                f"GPOccMapperConfig.cull_outside_grid must be a bool, got {self.cull_outside_grid!r}"
            )
        if not isinstance(self.free_space_carving, bool):
            raise ValueError(
                f"GPOccMapperConfig.free_space_carving must be a bool, got {self.free_space_carving!r}"
            )
        if not self.carving_margin >= 0:
            raise ValueError(f"GPOccMapperConfig.carving_margin must be >= 0, got {self.carving_margin}")
        check_occupancy_threshold(self.occupancy_threshold, "GPOccMapperConfig.occupancy_threshold")
        w = self.stream_window
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise ValueError(f"GPOccMapperConfig.stream_window must be None or an int >= 1, got {w!r}")
        m = self.splat_radius_sigmas
        if m is not None and (isinstance(m, bool) or not isinstance(m, int | float) or not 1.0 <= m <= 5.0):
            raise ValueError(
                f"GPOccMapperConfig.splat_radius_sigmas must be None or a number of sigmas in [1, 5], got {m!r}"
            )
        for name in ("keyframe_translation", "keyframe_rotation_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v < math.inf:
                raise ValueError(f"GPOccMapperConfig.{name} must be a finite number >= 0, got {v!r}")
        k = self.keyframe_every
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise ValueError(f"GPOccMapperConfig.keyframe_every must be an int >= 0, got {k!r}")
        if k and (self.keyframe_translation or self.keyframe_rotation_deg):
            raise ValueError(
                f"GPOccMapperConfig.keyframe_every={k} integrates every {k}-th step whatever the camera "
                "did: set keyframe_translation and keyframe_rotation_deg to 0 with it (they are "
                f"{self.keyframe_translation} and {self.keyframe_rotation_deg})"
            )
        if self.observed_margin < 0:
            raise ValueError(f"GPOccMapperConfig.observed_margin must be >= 0, got {self.observed_margin}")
        n = self.anchors_per_ray
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValueError(f"GPOccMapperConfig.anchors_per_ray must be None or an int >= 1, got {n!r}")
        if self.occupancy_field not in OCCUPANCY_FIELD_MODES:
            raise ValueError(
                f"GPOccMapperConfig.occupancy_field must be one of {OCCUPANCY_FIELD_MODES}, "
                f"got {self.occupancy_field!r}"
            )
