"""Pinhole camera model and frame conventions (docs/architecture.md §3).

- Camera frame: OpenCV (x right, y down, z forward). A pose is camera-to-world, 4x4.
- pyrender uses the OpenGL camera (y up, z backward); :func:`opencv_to_opengl_pose` is the one
  place that converts, and only the renderer calls it.
- Pixel (u, v) has its centre at (u + 0.5, v + 0.5): a symmetric camera has cx = W / 2.
- Depth images are z-depth in metres (0 = no hit); the network's depth is the range along the
  unit ray (the paper's ``x_surf = d * r``, Sec. "Ray-based Volumetric Sampling").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpocc_env.core.config import StrictConfig

_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class CameraIntrinsics(StrictConfig):
    """Pinhole intrinsics in pixels for an image of ``width`` x ``height``.

    Attributes:
        fx: Focal length along x, pixels.
        fy: Focal length along y, pixels.
        cx: Principal point x, pixels (image left edge = 0).
        cy: Principal point y, pixels (image top edge = 0).
        width: Image width, pixels.
        height: Image height, pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(
                f"CameraIntrinsics: width and height must be positive, got {self.width}x{self.height}"
            )
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"CameraIntrinsics: fx and fy must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_hfov(cls, hfov_deg: float, width: int, height: int) -> CameraIntrinsics:
        """Square pixels, centred principal point, horizontal field of view ``hfov_deg``."""
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"CameraIntrinsics.from_hfov: hfov_deg must be in (0, 180), got {hfov_deg}")
        f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(fx=f, fy=f, cx=width / 2.0, cy=height / 2.0, width=int(width), height=int(height))

    @classmethod
    def from_matrix(cls, K: np.ndarray, width: int, height: int) -> CameraIntrinsics:
        """From a 3x3 intrinsics matrix ``K`` (pixels)."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"CameraIntrinsics.from_matrix: K must be 3x3, got shape {K.shape}")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 intrinsics matrix, float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the same camera at ``factor`` times the resolution (e.g. 0.25 for F^(1/4)).

        With pixel centres at (u + 0.5), scaling the whole pixel grid scales fx, fy, cx and cy alike.
        """
        w, h = round(self.width * factor), round(self.height * factor)
        return CameraIntrinsics(self.fx * factor, self.fy * factor, self.cx * factor, self.cy * factor, w, h)


def pixel_rays(intrinsics: CameraIntrinsics, normalize: bool = True) -> np.ndarray:
    """Rays through every pixel centre, camera frame (OpenCV).

    Returns:
        ``[H, W, 3]`` float64: unit rays when ``normalize`` (the paper's r_(u,v)), else rays with z = 1.
    """
    u = np.arange(intrinsics.width, dtype=np.float64) + 0.5
    v = np.arange(intrinsics.height, dtype=np.float64) + 0.5
    uu, vv = np.meshgrid(u, v, indexing="xy")
    x = (uu - intrinsics.cx) / intrinsics.fx
    y = (vv - intrinsics.cy) / intrinsics.fy
    rays = np.stack([x, y, np.ones_like(x)], axis=-1)
    if normalize:
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    return rays


def z_depth_to_range(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Convert a z-depth image ``[H, W]`` (metres) to range along the unit ray; 0 stays 0."""
    rays_z1 = pixel_rays(intrinsics, normalize=False)
    return depth * np.linalg.norm(rays_z1, axis=-1)


def range_to_z_depth(rng: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Inverse of :func:`z_depth_to_range`."""
    rays_z1 = pixel_rays(intrinsics, normalize=False)
    return rng / np.linalg.norm(rays_z1, axis=-1)


def backproject_depth(
    depth: np.ndarray,  # [H, W] z-depth, metres
    intrinsics: CameraIntrinsics,
    cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a z-depth image into world points.

    Returns:
        ``(points [N, 3] world, valid [H, W] bool)``: the points of pixels with depth > 0, row-major.
    """
    valid = depth > 0
    rays_z1 = pixel_rays(intrinsics, normalize=False)  # [H, W, 3] camera
    pts_cam = rays_z1[valid] * depth[valid][:, None]
    pts_world = pts_cam @ cam_to_world[:3, :3].T + cam_to_world[:3, 3]
    return pts_world, valid


def opencv_to_opengl_pose(cam_to_world: np.ndarray) -> np.ndarray:
    """Camera-to-world pose of an OpenCV camera -> the same camera in OpenGL convention (pyrender)."""
    return np.asarray(cam_to_world, dtype=np.float64) @ _CV_TO_GL


def look_at_pose(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """OpenCV camera-to-world pose at ``eye`` looking at ``target`` (world, z up by default)."""
    eye = np.asarray(eye, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: pick any horizontal x
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # y down in image = -up for a level camera
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def pose_from_yaw_pitch(position: np.ndarray, yaw: float, pitch: float = 0.0) -> np.ndarray:
    """OpenCV camera-to-world pose at ``position`` (world) with heading ``yaw`` and ``pitch`` (radians).

    ``yaw`` is measured counter-clockwise from the world +x axis about +z; ``pitch`` > 0 looks up.
    """
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    forward = np.array([cy * cp, sy * cp, sp])
    right = np.array([sy, -cy, 0.0])  # forward x up, horizontal
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, np.asarray(position, float)
    return pose
