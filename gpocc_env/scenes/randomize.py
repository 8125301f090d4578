"""Domain randomisation of a semantic scene: appearance, furniture proportions, clutter, pillars.

A model trained on one generator's look learns that look (its palettes, its textures, its box
furniture) and fails on rooms from elsewhere. :func:`randomize_scene` widens the training
distribution after a scene has been generated: it never touches the generator's random stream,
so ``generate_scene(seed)`` stays byte-identical, and the ground truth is voxelised from the
randomised scene, so labels and geometry stay consistent.

What it varies (each from its own draw of the given ``rng``):
- the appearance of every part: kept, plain grey (an untextured mesh, as many files are),
  a random colour, or a random procedural texture (checker, stripes, noise);
- the proportions of floor-standing furniture (each instance scaled about its footprint centre);
- clutter: boxes, cylinders and spheres of class ``objects`` on the floor;
- pillars: wall-class boxes standing on the floor (rooms that are not empty boxes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from PIL import Image

from gpocc_env.core.classes import ClassId
from gpocc_env.core.config import StrictConfig
from gpocc_env.scenes.scene import ScenePart, SemanticScene

# Classes whose floor-standing instances may be rescaled (walls, floors, ceilings, windows keep theirs).
_FURNITURE_CLASSES: frozenset[int] = frozenset(
    int(c)
    for c in (
        ClassId.CHAIR,
        ClassId.BED,
        ClassId.SOFA,
        ClassId.TABLE,
        ClassId.TVS,
        ClassId.FURNITURE,
        ClassId.OBJECTS,
    )
)


def _check_unit(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"SceneRandomization.{name} must be a probability in [0, 1], got {value}")


def _check_range(name: str, lo_hi: tuple[float, float], minimum: float) -> None:
    lo, hi = lo_hi
    if not minimum <= lo <= hi:
        raise ValueError(f"SceneRandomization.{name} must satisfy {minimum} <= min <= max, got {lo_hi}")


@dataclass(frozen=True)
class SceneRandomization(StrictConfig):
    """How :func:`randomize_scene` varies a scene.

    Attributes:
        keep_appearance: Probability that a part keeps its colour / texture.
        grey: Probability that a part becomes plain grey (of the rest, drawn in this order).
        random_color: Probability that a part gets a uniform random colour.
        random_texture: Probability that a part gets a random procedural texture. The four
            probabilities are normalised to sum to 1.
        grey_level: ``(min, max)`` grey value of a plain grey part, 0..255.
        scale_probability: Probability that a floor-standing furniture instance is rescaled.
        scale_xy: ``(min, max)`` horizontal scale factor (x and y drawn independently).
        scale_z: ``(min, max)`` vertical scale factor.
        clutter: ``(min, max)`` clutter primitives added on the floor.
        clutter_size: ``(min, max)`` edge length / diameter of a clutter primitive, metres.
        pillars: ``(min, max)`` wall-class pillars added on the floor.
        texture_size: Side of a random texture tile, pixels.
    """

    keep_appearance: float = 0.3
    grey: float = 0.25
    random_color: float = 0.3
    random_texture: float = 0.15
    grey_level: tuple[float, float] = (70.0, 215.0)
    scale_probability: float = 0.7
    scale_xy: tuple[float, float] = (0.75, 1.3)
    scale_z: tuple[float, float] = (0.8, 1.3)
    clutter: tuple[int, int] = (0, 6)
    clutter_size: tuple[float, float] = (0.1, 0.6)
    pillars: tuple[int, int] = (0, 2)
    texture_size: int = 16

    def __post_init__(self) -> None:
        for name in ("keep_appearance", "grey", "random_color", "random_texture", "scale_probability"):
            _check_unit(name, getattr(self, name))
        if self.keep_appearance + self.grey + self.random_color + self.random_texture <= 0:
            raise ValueError("SceneRandomization: the four appearance probabilities must not all be zero")
        _check_range("grey_level", self.grey_level, 0.0)
        if self.grey_level[1] > 255:
            raise ValueError(f"SceneRandomization.grey_level must be within 0..255, got {self.grey_level}")
        _check_range("scale_xy", self.scale_xy, 0.1)
        _check_range("scale_z", self.scale_z, 0.1)
        _check_range("clutter", self.clutter, 0)
        _check_range("clutter_size", self.clutter_size, 0.01)
        _check_range("pillars", self.pillars, 0)
        if not 2 <= self.texture_size <= 256:
            raise ValueError(f"SceneRandomization.texture_size must be in [2, 256], got {self.texture_size}")


def _random_texture(rng: np.random.Generator, size: int) -> Image.Image:
    """A ``size`` x ``size`` RGB tile: a checker, stripes or value noise between two random colours."""
    a, b = rng.uniform(0, 255, size=(2, 3))
    kind = int(rng.integers(3))
    ij = np.arange(size)
    if kind == 0:
        cells = int(rng.integers(1, 5))
        c = ij * 2 * cells // size
        mix = ((c[:, None] + c[None, :]) % 2).astype(np.float64)
    elif kind == 1:
        mix = np.tile(((ij * int(rng.integers(2, 9)) // size) % 2).astype(np.float64), (size, 1))
    else:
        mix = rng.uniform(0, 1, size=(size, size))
    img = a[None, None, :] * (1 - mix[..., None]) + b[None, None, :] * mix[..., None]
    return Image.fromarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def _flat_color(mesh: trimesh.Trimesh, rgb: np.ndarray) -> trimesh.Trimesh:
    out = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces.copy(), process=False)
    rgba = np.concatenate([np.clip(np.rint(rgb), 0, 255), [255]]).astype(np.uint8)
    out.visual = trimesh.visual.ColorVisuals(out, vertex_colors=np.tile(rgba, (len(out.vertices), 1)))
    return out


def _textured(mesh: trimesh.Trimesh, image: Image.Image, tile_m: float) -> trimesh.Trimesh:
    """``mesh`` with planar UVs on its two longest bounding-box axes (metres / ``tile_m``)."""
    out = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces.copy(), process=False)
    extent = np.ptp(out.vertices, axis=0)
    u_axis, v_axis = np.argsort(extent)[::-1][:2]
    uv = out.vertices[:, [u_axis, v_axis]] / tile_m
    material = trimesh.visual.material.SimpleMaterial(image=image)
    out.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    return out


def _appearance(rng: np.random.Generator, part: ScenePart, config: SceneRandomization) -> ScenePart:
    p = np.array([config.keep_appearance, config.grey, config.random_color, config.random_texture])
    mode = int(rng.choice(4, p=p / p.sum()))
    if mode == 0:
        return part
    if mode == 1:
        mesh = _flat_color(part.mesh, np.full(3, rng.uniform(*config.grey_level)))
    elif mode == 2:
        mesh = _flat_color(part.mesh, rng.uniform(15, 240, size=3))
    else:
        mesh = _textured(part.mesh, _random_texture(rng, config.texture_size), float(rng.uniform(0.2, 1.5)))
    return ScenePart(mesh, part.class_id, part.instance_id, part.kind, part.name)


def _rescale_instances(
    rng: np.random.Generator, parts: list[ScenePart], floor_z: float, config: SceneRandomization
) -> list[ScenePart]:
    """Floor-standing furniture instances scaled about their footprint centre (base kept on the floor)."""
    by_instance: dict[int, list[int]] = {}
    for i, part in enumerate(parts):
        if part.kind == "solid" and part.class_id in _FURNITURE_CLASSES:
            by_instance.setdefault(part.instance_id, []).append(i)
    out = list(parts)
    for instance in sorted(by_instance):
        members = by_instance[instance]
        scale = np.array(
            [rng.uniform(*config.scale_xy), rng.uniform(*config.scale_xy), rng.uniform(*config.scale_z)]
        )
        if rng.random() >= config.scale_probability:
            continue
        lo = np.min([parts[i].mesh.bounds[0] for i in members], axis=0)
        hi = np.max([parts[i].mesh.bounds[1] for i in members], axis=0)
        if lo[2] > floor_z + 0.05:  # on a table or shelf: its support keeps it where it is
            continue
        pivot = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        for i in members:
            part = parts[i]
            mesh = part.mesh.copy()
            mesh.vertices = (np.asarray(mesh.vertices) - pivot) * scale + pivot
            out[i] = ScenePart(mesh, part.class_id, part.instance_id, part.kind, part.name)
    return out


def _floor_point(rng: np.random.Generator, scene: SemanticScene, margin: float) -> np.ndarray | None:
    """A random xy on the navigable floor at least ``margin`` inside its bounding box, or None."""
    lo = np.min([p.min(axis=0) for p in scene.floor_polygons], axis=0) + margin
    hi = np.max([p.max(axis=0) for p in scene.floor_polygons], axis=0) - margin
    if np.any(hi <= lo):
        return None
    for _ in range(20):
        xy = rng.uniform(lo, hi)
        if bool(scene.contains_xy(xy[None])[0]):
            return xy
    return None


def _primitive(rng: np.random.Generator, size: float, xy: np.ndarray, z0: float) -> trimesh.Trimesh:
    kind = int(rng.integers(3))
    if kind == 0:
        dims = size * rng.uniform(0.5, 1.0, size=3)
        mesh = trimesh.creation.box(extents=dims)
        mesh.apply_translation([xy[0], xy[1], z0 + dims[2] / 2])
        mesh.apply_transform(
            trimesh.transformations.rotation_matrix(rng.uniform(0, np.pi), [0, 0, 1], [*xy, 0])
        )
    elif kind == 1:
        height = size * rng.uniform(0.5, 1.5)
        mesh = trimesh.creation.cylinder(radius=size / 2, height=height, sections=12)
        mesh.apply_translation([xy[0], xy[1], z0 + height / 2])
    else:
        mesh = trimesh.creation.icosphere(subdivisions=1, radius=size / 2)
        mesh.apply_translation([xy[0], xy[1], z0 + size / 2])
    return mesh


def randomize_scene(
    scene: SemanticScene, rng: np.random.Generator, config: SceneRandomization
) -> SemanticScene:
    """A randomised copy of ``scene`` (the input is not changed).

    Args:
        scene: Any semantic scene (procedural or loaded from a file).
        rng: The randomisation's own stream (never the generator's).
        config: What to vary.

    Returns:
        A new :class:`SemanticScene` with the same floor polygons and name, ``metadata["randomized"]``
        set, and the parts rescaled, recoloured and extended by clutter and pillars.
    """
    parts = _rescale_instances(rng, list(scene.parts), scene.floor_z, config)
    next_instance = max(p.instance_id for p in parts) + 1
    added: list[ScenePart] = []
    n_clutter = int(rng.integers(config.clutter[0], config.clutter[1] + 1))
    n_pillars = int(rng.integers(config.pillars[0], config.pillars[1] + 1))
    for k in range(n_clutter + n_pillars):
        pillar = k >= n_clutter
        size = float(rng.uniform(0.25, 0.5)) if pillar else float(rng.uniform(*config.clutter_size))
        xy = _floor_point(rng, scene, margin=size)
        if xy is None:
            continue
        if pillar:
            height = float(scene.bounds[1, 2] - scene.floor_z)
            mesh = trimesh.creation.box(extents=[size, size, height])
            mesh.apply_translation([xy[0], xy[1], scene.floor_z + height / 2])
            class_id, name = int(ClassId.WALL), f"randomized/pillar{k}"
        else:
            mesh = _primitive(rng, size, xy, scene.floor_z)
            class_id, name = int(ClassId.OBJECTS), f"randomized/clutter{k}"
        mesh = _flat_color(mesh, rng.uniform(15, 240, size=3))
        added.append(ScenePart(mesh, class_id, next_instance, "solid", name))
        next_instance += 1
    parts = [_appearance(rng, p, config) for p in parts + added]
    return SemanticScene(
        parts=parts,
        floor_polygons=scene.floor_polygons,
        floor_z=scene.floor_z,
        name=scene.name,
        metadata={**scene.metadata, "randomized": True},
    )
