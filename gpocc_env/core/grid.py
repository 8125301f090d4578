"""Voxel grids: the world-aligned scene grid and the camera-yawed local grid (docs/architecture.md §3 "Voxel size" / "Scene grid").

A grid is an origin, a voxel size, a shape and a grid-to-world rotation. Voxel ``(i, j, k)`` has
its centre at ``origin + R @ ((i, j, k) + 0.5) * voxel_size`` in the world frame (z up, metres).

The per-frame local grid follows Occ-ScanNet: 60 x 60 x 36 voxels of 0.08 m (4.8 x 4.8 x 2.88 m),
gravity-aligned and yawed with the camera; its axes are x = the camera's horizontal heading,
y = left of it, z = up. It covers 0..4.8 m ahead, -2.4..2.4 m sideways and from the floor under
the camera up 2.88 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gpocc_env.core.config import StrictConfig
from gpocc_env.core.limits import check_grid_voxels

VOXEL_SIZE: float = 0.08
LOCAL_GRID_SHAPE: tuple[int, int, int] = (60, 60, 36)


@dataclass(frozen=True)
class VoxelGridSpec(StrictConfig):
    """A regular voxel grid placed in the world.

    Attributes:
        origin: ``[3]`` world position of the grid's minimum corner (corner of voxel (0, 0, 0)).
        voxel_size: Edge length of a voxel, metres.
        shape: ``(X, Y, Z)`` voxel counts.
        rotation: ``[3, 3]`` grid-to-world rotation (identity for the world-aligned scene grid).
    """

    origin: np.ndarray
    voxel_size: float
    shape: tuple[int, int, int]
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        rotation = np.asarray(self.rotation, dtype=np.float64)
        if origin.shape != (3,):
            raise ValueError(f"VoxelGridSpec.origin must have 3 values, got shape {origin.shape}")
        if rotation.shape != (3, 3):
            raise ValueError(f"VoxelGridSpec.rotation must be 3x3, got shape {rotation.shape}")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ValueError("VoxelGridSpec.rotation must be a proper rotation (orthonormal, det +1)")
        if not self.voxel_size > 0:
            raise ValueError(f"VoxelGridSpec.voxel_size must be positive, got {self.voxel_size}")
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 3 or min(shape) <= 0:
            raise ValueError(f"VoxelGridSpec.shape must be 3 positive ints, got {self.shape}")
        origin.setflags(write=False)
        rotation.setflags(write=False)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "voxel_size", float(self.voxel_size))

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def around_bounds(cls, bounds: np.ndarray, voxel_size: float = VOXEL_SIZE, pad: int = 0) -> VoxelGridSpec:
        """World-aligned grid covering ``bounds`` (``[2, 3]`` min / max corner), ``pad`` voxels each side.

        Raises:
            ValueError: Bounds with NaN / inf, or a grid of more than
                :data:`~gpocc_env.core.limits.MAX_GRID_VOXELS` voxels (checked before anything is allocated).
        """
        bounds = np.asarray(bounds, dtype=np.float64)
        if not np.isfinite(bounds).all():
            raise ValueError(f"VoxelGridSpec.around_bounds: bounds {bounds.tolist()} hold NaN or inf")
        if not voxel_size > 0:
            raise ValueError(f"VoxelGridSpec.around_bounds: voxel_size must be positive, got {voxel_size}")
        lo = np.floor(bounds[0] / voxel_size) * voxel_size - pad * voxel_size
        hi = np.ceil(bounds[1] / voxel_size) * voxel_size + pad * voxel_size
        counts = np.maximum(np.round((hi - lo) / voxel_size), 1)
        check_grid_voxels([float(c) for c in counts], voxel_size, "scene grid")
        shape = tuple(int(s) for s in counts)
        return cls(origin=lo, voxel_size=voxel_size, shape=shape)  # type: ignore[arg-type]

    # --- geometry -----------------------------------------------------------------------------
    @property
    def num_voxels(self) -> int:
        return int(np.prod(self.shape))

    @property
    def extent(self) -> np.ndarray:
        """``[3]`` size of the grid along its own axes, metres."""
        return np.asarray(self.shape, dtype=np.float64) * self.voxel_size

    @property
    def grid_to_world(self) -> np.ndarray:
        """``[4, 4]`` transform from grid-frame metres (corner at 0) to world."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.rotation, self.origin
        return T

    def centers(self) -> np.ndarray:
        """``[X, Y, Z, 3]`` world positions of all voxel centres, float64."""
        axes = [(np.arange(n) + 0.5) * self.voxel_size for n in self.shape]
        local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        return local @ self.rotation.T + self.origin

    def world_to_grid(self, points: np.ndarray) -> np.ndarray:
        """``[N, 3]`` world points -> continuous voxel coordinates (voxel (i, j, k) spans [i, i+1))."""
        return ((np.asarray(points, dtype=np.float64) - self.origin) @ self.rotation) / self.voxel_size

    def world_to_index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``[N, 3]`` world points -> ``(indices [N, 3] int64, inside [N] bool)``."""
        idx = np.floor(self.world_to_grid(points)).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)
        return idx, inside

    def crop(self, lo: np.ndarray, hi: np.ndarray) -> VoxelGridSpec:
        """Sub-grid of voxel index range ``[lo, hi)`` (clipped to this grid), same voxel size and rotation."""
        lo = np.clip(np.asarray(lo, dtype=np.int64), 0, np.asarray(self.shape))
        hi = np.clip(np.asarray(hi, dtype=np.int64), lo + 1, np.asarray(self.shape))
        origin = self.origin + self.rotation @ (lo * self.voxel_size)
        return VoxelGridSpec(origin, self.voxel_size, tuple(int(s) for s in hi - lo), self.rotation)  # type: ignore[arg-type]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, VoxelGridSpec):
            return NotImplemented
        return (
            self.shape == other.shape
            and math.isclose(self.voxel_size, other.voxel_size)
            and np.allclose(self.origin, other.origin)
            and np.allclose(self.rotation, other.rotation)
        )

    def __hash__(self) -> int:
        return hash((self.shape, round(self.voxel_size, 9), tuple(np.round(self.origin, 9))))

    def to_dict(self) -> dict:
        return {
            "origin": self.origin.tolist(),
            "voxel_size": self.voxel_size,
            "shape": list(self.shape),
            "rotation": self.rotation.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> VoxelGridSpec:
        cls.check_keys(d)
        return cls(
            np.asarray(d["origin"]),
            d["voxel_size"],
            tuple(d["shape"]),
            np.asarray(d.get("rotation", np.eye(3))),
        )  # type: ignore[arg-type]


def heading_yaw(cam_to_world: np.ndarray) -> float:
    """Yaw (radians, CCW from world +x about +z) of the camera's horizontal heading.

    The optical axis (camera +z) projected on the ground plane; when the camera looks straight
    up or down, the image-up direction (camera -y) is used instead.
    """
    fwd = np.asarray(cam_to_world, dtype=np.float64)[:3, 2]
    if math.hypot(fwd[0], fwd[1]) < 1e-6:
        fwd = -np.asarray(cam_to_world, dtype=np.float64)[:3, 1] * np.sign(fwd[2] or 1.0)
    return math.atan2(fwd[1], fwd[0])


def local_grid_for_pose(
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    floor_z: float,
    voxel_size: float = VOXEL_SIZE,
    shape: tuple[int, int, int] = LOCAL_GRID_SHAPE,
) -> VoxelGridSpec:
    """The Occ-ScanNet local grid for a camera pose (see the module docstring).

    Args:
        cam_to_world: Camera pose.
        floor_z: World height of the floor under the camera; the grid starts there.
        voxel_size: Voxel edge, metres (0.08).
        shape: Voxel counts (60, 60, 36): ahead, sideways, up.
    """
    yaw = heading_yaw(cam_to_world)
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # columns: ahead, left, up
    cam = np.asarray(cam_to_world, dtype=np.float64)[:3, 3]
    half_side = shape[1] * voxel_size / 2.0
    origin = np.array([cam[0], cam[1], floor_z]) + rotation @ np.array([0.0, -half_side, 0.0])
    return VoxelGridSpec(origin=origin, voxel_size=voxel_size, shape=shape, rotation=rotation)
