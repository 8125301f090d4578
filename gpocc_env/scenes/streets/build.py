"""Geometry of a street scene: road surfaces, sidewalks, blocks (buildings, parks, lots, a construction site).

Every shape is a :class:`~gpocc_env.scenes.procedural.primitives.Geom` tagged with its outdoor class
and its voxelisation kind; :class:`StreetBuilder` keeps that list (the voxeliser fills each solid on
its own, so that touching shapes of one class cannot confuse the parity fill) and merges it into one
mesh per class for the renderer (llvmpipe's cost is per draw call, and a part is a draw call for the
label pass of the pyrender backend).

Heights: the road surface is the plane z = 0; every flat ground (road, sidewalk, lot, terrain) is a
slab between z = -0.2 and at most +0.15, so that the ground is one layer of the 0.5 m grid whose faces
sit at z = -0.25 and z = +0.25 (:func:`gpocc_env.scenes.streets.ground_truth.street_grid`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from gpocc_env.core.classes import OutdoorClassId as C
from gpocc_env.scenes.procedural.primitives import Geom, box
from gpocc_env.scenes.scene import PartKind, ScenePart
from gpocc_env.scenes.streets.actors import PARKED_VEHICLES, TEMPLATES
from gpocc_env.scenes.streets.config import StreetConfig
from gpocc_env.scenes.streets.network import RoadNetwork

GROUND_BOTTOM_Z: float = -0.2
# Flat ground, and the buildings and poles (manmade): surfaces in the ground truth (ground_truth.py says why).
_SHELL_CLASSES = {
    int(C.DRIVEABLE_SURFACE),
    int(C.SIDEWALK),
    int(C.OTHER_FLAT),
    int(C.TERRAIN),
    int(C.MANMADE),
}

# Albedo per class (the camera images; the labels come from the class ids).
_ALBEDO: dict[int, tuple[int, int, int]] = {
    int(C.DRIVEABLE_SURFACE): (70, 70, 75),
    int(C.SIDEWALK): (170, 165, 155),
    int(C.OTHER_FLAT): (125, 120, 110),
    int(C.TERRAIN): (95, 140, 60),
    int(C.VEGETATION): (40, 110, 40),
    int(C.MANMADE): (150, 150, 155),
    int(C.BARRIER): (235, 235, 230),
    int(C.TRAFFIC_CONE): (250, 110, 20),
}


@dataclass(frozen=True)
class Obstacle:
    """A footprint the ego vehicle must not touch: an oriented rectangle, world xy metres / radians."""

    cx: float
    cy: float
    half_x: float
    half_y: float
    yaw: float = 0.0


@dataclass
class StreetBuilder:
    """Collects the tagged shapes of a street scene and the obstacle footprints.

    Attributes:
        shapes: ``(class id, kind, geom)`` of every shape, in generation order.
        obstacles: Footprints of the solids standing where a vehicle could drive into them.
    """

    shapes: list[tuple[int, PartKind, Geom]] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)

    def add(
        self, class_id: int, geom: Geom, rgb: tuple[int, int, int] | None = None, obstacle: bool = False
    ) -> None:
        rgba = np.array((*(rgb or _ALBEDO[int(class_id)]), 255), dtype=np.uint8)
        kind: PartKind = "shell" if int(class_id) in _SHELL_CLASSES else "solid"
        self.shapes.append((int(class_id), kind, Geom(geom.vertices, geom.faces, rgba)))
        if obstacle:
            (x0, y0, _), (x1, y1, _) = geom.bounds
            self.obstacles.append(Obstacle((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2))

    def add_actor(self, name: str, x: float, y: float, yaw: float) -> None:
        """A parked vehicle (part of the static scene) and its footprint."""
        tpl = TEMPLATES[name]
        for geom in tpl.geoms(x, y, yaw):
            self.shapes.append((tpl.class_id, "solid", geom))
        hx, hy = tpl.half_extent
        self.obstacles.append(Obstacle(x, y, float(hx), float(hy), yaw))

    def parts(self) -> list[ScenePart]:
        """One part per class (merged meshes with vertex colours), in class order."""
        out = []
        for class_id in sorted({c for c, _, _ in self.shapes}):
            geoms = [(k, g) for c, k, g in self.shapes if c == class_id]
            verts, faces, colors, offset = [], [], [], 0
            for _, g in geoms:
                verts.append(g.vertices)
                faces.append(g.faces + offset)
                colors.append(np.tile(g.color, (len(g.vertices), 1)))
                offset += len(g.vertices)
            mesh = trimesh.Trimesh(
                np.concatenate(verts).astype(np.float32).astype(np.float64),
                np.concatenate(faces),
                process=False,
            )
            mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.concatenate(colors))
            name = C(class_id).name.lower()
            out.append(ScenePart(mesh, class_id, len(out) + 1, geoms[0][0], name, class_set="outdoor"))
        return out


def _slab(x0: float, y0: float, x1: float, y1: float, top: float) -> Geom:
    return box((x0, y0, GROUND_BOTTOM_Z), (x1, y1, top))


def build_roads(b: StreetBuilder, net: RoadNetwork, config: StreetConfig) -> None:
    """Carriageways (one slab per road, crossing at the intersections) and dashed centre lines."""
    hw = net.half_width
    x0, x1, y0, y1 = net.xs[0] - hw, net.xs[-1] + hw, net.ys[0] - hw, net.ys[-1] + hw
    for y in net.ys:
        b.add(C.DRIVEABLE_SURFACE, _slab(x0, y - hw, x1, y + hw, 0.0))
    for x in net.xs:
        b.add(C.DRIVEABLE_SURFACE, _slab(x - hw, y0, x + hw, y1, 0.0))
    white = (225, 225, 225)
    for y in net.ys:  # dashes between the intersections, 0.01 m proud of the road
        for xa, xb in zip(net.xs[:-1], net.xs[1:], strict=True):
            for s in np.arange(xa + hw + 2.0, xb - hw - 3.0, 9.0):
                b.add(C.DRIVEABLE_SURFACE, box((s, y - 0.08, 0.0), (s + 3.0, y + 0.08, 0.01)), white)
    for x in net.xs:
        for ya, yb in zip(net.ys[:-1], net.ys[1:], strict=True):
            for s in np.arange(ya + hw + 2.0, yb - hw - 3.0, 9.0):
                b.add(C.DRIVEABLE_SURFACE, box((x - 0.08, s, 0.0), (x + 0.08, s + 3.0, 0.01)), white)


def land_cells(net: RoadNetwork, bounds: np.ndarray) -> list[tuple[float, float, float, float, bool]]:
    """``(x0, y0, x1, y1, inner)`` of the land between the roads (``inner``: surrounded by roads)."""
    hw = net.half_width
    xe = [bounds[0, 0], *net.xs, bounds[1, 0]]
    ye = [bounds[0, 1], *net.ys, bounds[1, 1]]
    cells = []
    for i in range(len(xe) - 1):
        for j in range(len(ye) - 1):
            xa = xe[i] + (hw if i > 0 else 0.0)
            xb = xe[i + 1] - (hw if i + 1 < len(xe) - 1 else 0.0)
            ya = ye[j] + (hw if j > 0 else 0.0)
            yb = ye[j + 1] - (hw if j + 1 < len(ye) - 1 else 0.0)
            inner = 0 < i < len(xe) - 2 and 0 < j < len(ye) - 2
            cells.append((xa, ya, xb, yb, inner))
    return cells


def build_block(
    rng: np.random.Generator,
    b: StreetBuilder,
    cell: tuple[float, float, float, float, bool],
    config: StreetConfig,
) -> tuple[float, float, float, float]:
    """Sidewalk ring, street furniture along it, and the block's interior; returns the interior rect."""
    xa, ya, xb, yb, _inner = cell
    sw, curb = config.sidewalk_width_m, config.curb_height_m
    b.add(C.SIDEWALK, _slab(xa, ya, xb, ya + sw, curb))
    b.add(C.SIDEWALK, _slab(xa, yb - sw, xb, yb, curb))
    b.add(C.SIDEWALK, _slab(xa, ya + sw, xa + sw, yb - sw, curb))
    b.add(C.SIDEWALK, _slab(xb - sw, ya + sw, xb, yb - sw, curb))
    _street_furniture(rng, b, (xa, ya, xb, yb), curb)
    ix0, iy0, ix1, iy1 = xa + sw, ya + sw, xb - sw, yb - sw
    kind = rng.choice(["park", "built"], p=[config.park_probability, 1 - config.park_probability])
    if kind == "park":
        _park(rng, b, (ix0, iy0, ix1, iy1))
    else:
        _built(rng, b, (ix0, iy0, ix1, iy1), config)
    return ix0, iy0, ix1, iy1


def _street_furniture(
    rng: np.random.Generator, b: StreetBuilder, rect: tuple[float, ...], curb: float
) -> None:
    """Lamp poles and street trees 0.6 m from the curb, every 12-25 m along each side."""
    xa, ya, xb, yb = rect
    edges = [((xa, ya + 0.6), (xb, ya + 0.6)), ((xa, yb - 0.6), (xb, yb - 0.6))]
    edges += [((xa + 0.6, ya), (xa + 0.6, yb)), ((xb - 0.6, ya), (xb - 0.6, yb))]
    for p, q in edges:
        p, q = np.array(p), np.array(q)
        length = float(np.linalg.norm(q - p))
        for s in np.arange(4.0 + rng.uniform(0, 6), length - 4.0, rng.uniform(12.0, 25.0)):
            x, y = p + (q - p) * (s / length)
            if rng.random() < 0.55:
                b.add(
                    C.MANMADE,
                    box((x - 0.12, y - 0.12, curb), (x + 0.12, y + 0.12, curb + 6.0)),
                    obstacle=True,
                )
            else:
                _tree(rng, b, float(x), float(y), curb, trunk=0.3)


def _tree(
    rng: np.random.Generator, b: StreetBuilder, x: float, y: float, z0: float, trunk: float = 0.4
) -> None:
    h = rng.uniform(2.0, 3.0)
    r = rng.uniform(1.2, 2.2)
    b.add(
        C.VEGETATION,
        box((x - trunk / 2, y - trunk / 2, z0), (x + trunk / 2, y + trunk / 2, z0 + h)),
        (90, 65, 40),
        obstacle=True,
    )
    b.add(C.VEGETATION, box((x - r, y - r, z0 + h), (x + r, y + r, z0 + h + rng.uniform(2.0, 3.5))))


def _park(rng: np.random.Generator, b: StreetBuilder, rect: tuple[float, ...]) -> None:
    x0, y0, x1, y1 = rect
    b.add(C.TERRAIN, _slab(x0, y0, x1, y1, 0.1))
    area = (x1 - x0) * (y1 - y0)
    for _ in range(int(area / 120)):
        x, y = rng.uniform(x0 + 3, x1 - 3), rng.uniform(y0 + 3, y1 - 3)
        if rng.random() < 0.6:
            _tree(rng, b, float(x), float(y), 0.1)
        else:
            s = rng.uniform(0.6, 1.4)
            b.add(C.VEGETATION, box((x - s, y - s, 0.1), (x + s, y + s, 0.1 + rng.uniform(0.5, 1.2))))


def _built(rng: np.random.Generator, b: StreetBuilder, rect: tuple[float, ...], config: StreetConfig) -> None:
    """Lots of 12-24 m on a grid: buildings, and at most one paved lot or construction site."""
    x0, y0, x1, y1 = rect
    nx = int(np.clip((x1 - x0) // 12, 1, 3))
    ny = int(np.clip((y1 - y0) // 12, 1, 3))
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    special = int(rng.integers(nx * ny)) if rng.random() < config.lot_probability else -1
    site = special >= 0 and rng.random() < 0.5
    for k in range(nx * ny):
        lx0, lx1, ly0, ly1 = xs[k % nx], xs[k % nx + 1], ys[k // nx], ys[k // nx + 1]
        if k == special and min(lx1 - lx0, ly1 - ly0) >= 12.0:
            b.add(C.OTHER_FLAT, _slab(lx0, ly0, lx1, ly1, 0.05))
            (_construction_site if site else _parking_lot)(rng, b, (lx0, ly0, lx1, ly1))
            continue
        b.add(
            C.TERRAIN if rng.random() < 0.3 else C.OTHER_FLAT,
            _slab(lx0, ly0, lx1, ly1, 0.05 if rng.random() < 0.7 else 0.1),
        )
        m = rng.uniform(0.5, 2.0)
        grey = int(rng.integers(120, 210))
        rgb = (grey, int(grey * rng.uniform(0.85, 1.0)), int(grey * rng.uniform(0.7, 0.95)))
        b.add(C.MANMADE, box((lx0 + m, ly0 + m, 0.05), (lx1 - m, ly1 - m, rng.uniform(6.0, 30.0))), rgb)


def _parking_lot(rng: np.random.Generator, b: StreetBuilder, rect: tuple[float, ...]) -> None:
    x0, y0, x1, y1 = rect
    for x in np.arange(x0 + 2.5, x1 - 2.0, 3.0):
        if rng.random() < 0.6:
            name = str(rng.choice((*PARKED_VEHICLES[:3], "motorcycle")))
            b.add_actor(name, float(x), (y0 + y1) / 2 + float(rng.uniform(-0.3, 0.3)), np.pi / 2)


def _construction_site(rng: np.random.Generator, b: StreetBuilder, rect: tuple[float, ...]) -> None:
    """Barriers round the lot (a gap on one side), cones inside, a construction vehicle and a trailer."""
    x0, y0, x1, y1 = rect
    for x in np.arange(x0 + 1.0, x1 - 2.0, 2.2):
        b.add(C.BARRIER, box((x, y0 + 0.5, 0.05), (x + 1.8, y0 + 0.9, 1.05)))
        b.add(C.BARRIER, box((x, y1 - 0.9, 0.05), (x + 1.8, y1 - 0.5, 1.05)))
    for y in np.arange(y0 + 3.0, y1 - 4.0, 2.2):
        b.add(C.BARRIER, box((x0 + 0.5, y, 0.05), (x0 + 0.9, y + 1.8, 1.05)))
    for _ in range(int(rng.integers(4, 9))):
        x, y = rng.uniform(x0 + 3, x1 - 3), rng.uniform(y0 + 3, y1 - 3)
        b.add(C.TRAFFIC_CONE, box((x - 0.2, y - 0.2, 0.05), (x + 0.2, y + 0.2, 0.75)))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    b.add_actor("construction_vehicle", cx - 3.0, cy, float(rng.uniform(-np.pi, np.pi)))
    b.add_actor("trailer", cx + 3.5, cy + 2.0, 0.0)


def build_roadside(
    rng: np.random.Generator, b: StreetBuilder, net: RoadNetwork, config: StreetConfig
) -> None:
    """Cones and barriers on the sidewalk edge of a few road segments (roadworks)."""
    hw, curb = net.half_width, config.curb_height_m
    for _ in range(int(rng.integers(config.roadworks[0], config.roadworks[1] + 1))):
        if rng.random() < 0.5 and len(net.xs) > 1:
            j = int(rng.integers(len(net.ys)))
            i = int(rng.integers(len(net.xs) - 1))
            side = 1 if rng.random() < 0.5 else -1
            y = net.ys[j] + side * (hw + 1.2)
            for x in np.arange(net.xs[i] + hw + 5.0, net.xs[i + 1] - hw - 5.0, 2.0):
                cls = C.TRAFFIC_CONE if int((x - net.xs[i]) // 2) % 3 else C.BARRIER
                half = (0.2, 0.2) if cls == C.TRAFFIC_CONE else (0.9, 0.2)
                top = curb + (0.7 if cls == C.TRAFFIC_CONE else 1.0)
                b.add(
                    cls, box((x - half[0], y - half[1], curb), (x + half[0], y + half[1], top)), obstacle=True
                )
        else:
            i = int(rng.integers(len(net.xs)))
            j = int(rng.integers(len(net.ys) - 1)) if len(net.ys) > 1 else 0
            side = 1 if rng.random() < 0.5 else -1
            x = net.xs[i] + side * (hw + 1.2)
            y_hi = net.ys[j + 1] if len(net.ys) > 1 else net.ys[j] + 20.0
            for y in np.arange(net.ys[j] + hw + 5.0, y_hi - hw - 5.0, 2.0):
                cls = C.TRAFFIC_CONE if int((y - net.ys[j]) // 2) % 3 else C.BARRIER
                half = (0.2, 0.2) if cls == C.TRAFFIC_CONE else (0.2, 0.9)
                top = curb + (0.7 if cls == C.TRAFFIC_CONE else 1.0)
                b.add(
                    cls, box((x - half[0], y - half[1], curb), (x + half[0], y + half[1], top)), obstacle=True
                )
