"""The ego vehicle: a kinematic bicycle model, a pure-pursuit lane follower, and footprint collisions.

World frame: z up, metres; headings CCW from +x (radians). The state is integrated in
``substeps`` Euler steps per env step, and collisions are checked after each substep, so that a
thin pole is not jumped over at speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpocc_env.scenes.streets.network import Polyline, wrap_angle


@dataclass
class EgoState:
    """Position (m), heading (rad), speed (m/s, >= 0) and steering angle (rad) of the ego vehicle."""

    x: float
    y: float
    yaw: float
    speed: float
    steer: float = 0.0


def bicycle_step(
    state: EgoState, steer: float, accel: float, dt: float, wheelbase: float, max_speed: float
) -> EgoState:
    """One Euler step of the kinematic bicycle model (rear-axle reference, no reverse)."""
    speed = float(np.clip(state.speed + accel * dt, 0.0, max_speed))
    yaw = wrap_angle(state.yaw + speed / wheelbase * math.tan(steer) * dt)
    return EgoState(
        state.x + speed * math.cos(yaw) * dt, state.y + speed * math.sin(yaw) * dt, yaw, speed, steer
    )


def pure_pursuit(state: EgoState, path: Polyline, s: float, lookahead: float, wheelbase: float) -> float:
    """Steering angle (rad) that aims at the path point ``lookahead`` metres past arc length ``s``."""
    (tx, ty), _ = path.at(s + lookahead)
    dx, dy = tx - state.x, ty - state.y
    alpha = wrap_angle(math.atan2(dy, dx) - state.yaw)
    dist = max(math.hypot(dx, dy), 1e-6)
    return math.atan2(2.0 * wheelbase * math.sin(alpha), dist)


def rectangles_overlap(
    a: np.ndarray,  # [5] (cx, cy, half_x, half_y, yaw) world
    b: np.ndarray,  # [K, 5] the same per rectangle
) -> np.ndarray:
    """``[K]`` bool: oriented rectangle ``a`` overlaps each of ``b`` (separating-axis test, touching counts)."""
    b = np.atleast_2d(b)
    if len(b) == 0:
        return np.zeros(0, dtype=bool)

    def axes(yaw: np.ndarray) -> np.ndarray:  # [..., 2, 2] unit x and y axes
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)

    ax_a = axes(np.full(len(b), a[4]))  # [K, 2, 2]
    ax_b = axes(b[:, 4])
    half_a = np.broadcast_to(a[2:4], (len(b), 2))
    half_b = b[:, 2:4]
    d = b[:, :2] - a[:2]  # [K, 2]
    separated = np.zeros(len(b), dtype=bool)
    for axes_set in (ax_a, ax_b):
        for k in range(2):
            n = axes_set[:, k]  # [K, 2]
            ra = (
                np.abs(np.einsum("kj,kj->k", ax_a[:, 0], n)) * half_a[:, 0]
                + np.abs(np.einsum("kj,kj->k", ax_a[:, 1], n)) * half_a[:, 1]
            )
            rb = (
                np.abs(np.einsum("kj,kj->k", ax_b[:, 0], n)) * half_b[:, 0]
                + np.abs(np.einsum("kj,kj->k", ax_b[:, 1], n)) * half_b[:, 1]
            )
            separated |= np.abs(np.einsum("kj,kj->k", d, n)) > ra + rb
    return ~separated


def rectangles_overlap_reference(a: np.ndarray, b: np.ndarray, samples: int = 60) -> np.ndarray:
    """Sampling version of :func:`rectangles_overlap`: a dense grid of points of each rectangle (for tests)."""

    def points(r: np.ndarray) -> np.ndarray:
        u = np.linspace(-1.0, 1.0, samples)
        uu, vv = np.meshgrid(u * r[2], u * r[3])
        c, s = math.cos(r[4]), math.sin(r[4])
        return np.stack([r[0] + c * uu - s * vv, r[1] + s * uu + c * vv], -1).reshape(-1, 2)

    def inside(p: np.ndarray, r: np.ndarray) -> np.ndarray:
        c, s = math.cos(r[4]), math.sin(r[4])
        d = p - r[:2]
        lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        return (np.abs(lx) <= r[2]) & (np.abs(ly) <= r[3])

    return np.array([inside(points(a), r).any() or inside(points(r), a).any() for r in np.atleast_2d(b)])
