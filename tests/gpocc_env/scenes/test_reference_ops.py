"""Fast array ops of the scenes package against slow, obvious reference versions (seeded inputs)."""

from __future__ import annotations

from collections import Counter, deque

import numpy as np

from gpocc_env.scenes.io import Z_UP_TO_Y_UP, _rotated
from gpocc_env.scenes.loaders.common import AxisOptions
from gpocc_env.scenes.loaders.scans.common import majority_of_three as _face_labels
from gpocc_env.scenes.procedural.freespace import CELL, room_is_walkable
from gpocc_env.scenes.procedural.layout import Rect
from gpocc_env.scenes.procedural.primitives import box, cylinder


def _slow_face_labels(vertex_labels, faces):
    out = []
    for face in faces:
        votes = Counter(int(vertex_labels[i]) for i in face)
        label, count = votes.most_common(1)[0]
        out.append(label if count >= 2 else int(vertex_labels[face[0]]))
    return np.array(out)


def test_face_majority_vote_matches_reference():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 4, size=200)
    faces = rng.integers(0, 200, size=(500, 3))
    np.testing.assert_array_equal(_face_labels(labels, faces), _slow_face_labels(labels, faces))


def test_axis_conversions_match_rotation_matrices():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(50, 3))
    # y-up -> z-up is a +90 degree turn about x.
    rot_x = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    np.testing.assert_allclose(AxisOptions("y", 2.0).to_world(v), 2.0 * v @ rot_x.T, atol=1e-12)
    np.testing.assert_array_equal(AxisOptions("z").to_world(v), v)
    mesh = box((0, 0, 0), (1, 2, 3)).to_trimesh()
    mesh.vertices = v[: len(mesh.vertices)]
    np.testing.assert_allclose(_rotated(mesh, Z_UP_TO_Y_UP).vertices, mesh.vertices @ Z_UP_TO_Y_UP.T, atol=0)
    assert np.array_equal(_rotated(_rotated(mesh, Z_UP_TO_Y_UP), Z_UP_TO_Y_UP.T).vertices, mesh.vertices)


def _slow_walkable(interior, doors, obstacles, radius, min_fraction=0.6):
    """Per-cell point tests and a breadth-first flood fill on a dict grid."""
    pad = 0.3
    x0, y0 = interior.x0 - pad, interior.y0 - pad
    nx = int(np.ceil((interior.x1 - interior.x0 + 2 * pad) / CELL))
    ny = int(np.ceil((interior.y1 - interior.y0 + 2 * pad) / CELL))

    def inside(r, x, y):
        return r.x0 <= x <= r.x1 and r.y0 <= y <= r.y1

    def door_cell(g):
        if g.x1 - g.x0 > g.y1 - g.y0:
            return Rect(g.x0 + radius, g.y0 - radius, g.x1 - radius, g.y1 + radius)
        return Rect(g.x0 - radius, g.y0 + radius, g.x1 + radius, g.y1 - radius)

    cells = [door_cell(g) for g in doors]
    grown = [Rect(o.x0 - radius, o.y0 - radius, o.x1 + radius, o.y1 + radius) for o in obstacles]
    free = set()
    for i in range(nx):
        for j in range(ny):
            x, y = x0 + (i + 0.5) * CELL, y0 + (j + 0.5) * CELL
            ok = inside(interior.shrunk(radius), x, y) or any(inside(c, x, y) for c in cells)
            if ok and not any(inside(g, x, y) for g in grown):
                free.add((i, j))
    comp, sizes = {}, []
    for start in sorted(free):
        if start in comp:
            continue
        queue, comp[start] = deque([start]), len(sizes)
        size = 0
        while queue:
            i, j = queue.popleft()
            size += 1
            for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if n in free and n not in comp:
                    comp[n] = comp[start]
                    queue.append(n)
        sizes.append(size)
    if not sizes:
        return False
    if cells:
        mains = set()
        for c in cells:
            ids = [comp[(i, j)] for (i, j) in free if inside(c, x0 + (i + 0.5) * CELL, y0 + (j + 0.5) * CELL)]
            if not ids:
                return False
            mains.add(max(set(ids), key=lambda k: sizes[k]))
        if len(mains) != 1:
            return False
        main = mains.pop()
    else:
        main = int(np.argmax(sizes))
    return sizes[main] >= min_fraction * len(free)


def test_walkability_matches_flood_fill_reference():
    rng = np.random.default_rng(2)
    agree = Counter()
    for _ in range(12):
        w, d = rng.uniform(2.5, 4.0, size=2)
        interior = Rect(0.0, 0.0, float(w), float(d))
        doors = [
            Rect(-0.1, 0.6, 0.05, 1.5),
            Rect(float(w) - 0.05, float(d) - 1.4, float(w) + 0.1, float(d) - 0.5),
        ]
        obstacles = []
        for _ in range(int(rng.integers(1, 6))):
            cx, cy = rng.uniform(0, w), rng.uniform(0, d)
            sx, sy = rng.uniform(0.3, 2.0, size=2)
            obstacles.append(
                Rect(float(cx - sx / 2), float(cy - sy / 2), float(cx + sx / 2), float(cy + sy / 2))
            )
        fast = room_is_walkable(interior, doors, obstacles, 0.2)
        assert fast == _slow_walkable(interior, doors, obstacles, 0.2)
        agree[fast] += 1
    assert agree[True] > 0 and agree[False] > 0  # both outcomes were exercised


def test_primitives_are_closed_and_exact():
    b = box((0.1, 0.2, 0.3), (1.0, 2.0, 3.0)).to_trimesh()
    assert b.is_watertight and np.isclose(b.volume, 0.9 * 1.8 * 2.7)
    np.testing.assert_array_equal(b.bounds, np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]], dtype=np.float32))
    c = cylinder((1.0, 2.0), 0.5, 0.0, 2.0, sections=12).to_trimesh()
    assert c.is_watertight and len(c.faces) == 48
    # A 12-gon prism: area of the inscribed polygon times the height.
    assert np.isclose(c.volume, 0.5 * 12 * 0.25 * np.sin(2 * np.pi / 12) * 2.0, rtol=1e-6)
