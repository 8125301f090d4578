"""Loading GLB / glTF / OBJ scenes made elsewhere, classes taken from node / object names.

Each mesh node becomes one part, its node transform baked into the vertices. Its class is the
first of its node name, its geometry name and its ancestors' names (nearest first) that a
:class:`NameRules` rule matches, so ``Table/leg_1`` is a table. Parts sharing the nearest matching
node (the legs under ``Table``) share an instance id. A mesh named after a room's shell
(``RoomShell``, ``Structure``: :data:`STRUCTURE_WORDS`) that no rule matches holds floor, walls and
ceiling at once: its faces are classified by their normals and heights.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.loaders.checks import check_plausible_size
from gpocc_env.scenes.loaders.common import AxisOptions, check_file, floor_region, kind_for
from gpocc_env.scenes.loaders.name_rules import NameRules, name_words
from gpocc_env.scenes.loaders.scans.build import submesh
from gpocc_env.scenes.loaders.scans.geometry import classify_by_geometry
from gpocc_env.scenes.scene import ScenePart, SemanticScene

logger = logging.getLogger(__name__)

MESH_SUFFIXES = (".glb", ".gltf", ".obj")
# Names of a room's shell (floor, walls and ceiling in one mesh), classified by geometry.
STRUCTURE_WORDS = ("shell", "structure", "interior", "architecture", "envelope", "room", "building")


def _read(path: Path) -> trimesh.Scene:
    kwargs = {"split_objects": True, "split_groups": True} if path.suffix.lower() == ".obj" else {}
    try:
        return trimesh.load(str(path), force="scene", process=False, **kwargs)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise SceneLoadError(
            f"{path}: cannot read the file as {path.suffix[1:].upper()} ({type(err).__name__}: {err})",
            "unreadable",
        ) from err


def is_structure_name(name: str) -> bool:
    """A name of a room's shell (``RoomShell``, ``Structure``, ``Interior``, ``Room_01``): one mesh holding
    floor, walls and ceiling, whose faces are classified by geometry instead of by the name."""
    words = name_words(name)
    return any(f" {k} " in words for k in STRUCTURE_WORDS)


def structure_parts(mesh: trimesh.Trimesh, instance: int, node: str) -> list[ScenePart]:
    """The parts of a room-shell mesh: floor, wall and ceiling faces by normals and heights
    (:func:`~gpocc_env.scenes.loaders.scans.geometry.classify_by_geometry`), the rest objects."""

    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    classes, _ = classify_by_geometry(vertices, faces)
    colors = None
    if mesh.visual.kind == "vertex":
        colors = np.asarray(mesh.visual.vertex_colors)
    parts = []
    for class_id in np.unique(classes):
        sub = submesh(vertices, faces, colors, np.flatnonzero(classes == class_id))
        name = f"{node}/{ClassId(int(class_id)).name.lower()}"
        parts.append(ScenePart(sub, int(class_id), instance, kind_for(int(class_id), sub), name))
    return parts


def _ancestors(scene: trimesh.Scene, node: str) -> list[str]:
    parents = scene.graph.transforms.parents
    out = []
    while node in parents and parents[node] != scene.graph.base_frame:
        node = parents[node]
        out.append(node)
    return out


def load_mesh_scene(
    path: str | Path, rules: NameRules | None = None, axes: AxisOptions | None = None
) -> SemanticScene:
    """Load a GLB / glTF / OBJ file whose nodes or objects are named after what they are.

    Args:
        path: The file.
        rules: Name -> class rules; ``NameRules()`` (English keywords, unknown -> objects) by default.
        axes: Up axis and unit; y up (glTF's convention, and Blender's OBJ export) by default.

    Raises:
        SceneLoadError: Unreadable file, no triangle geometry, or no name matched any rule.
    """
    path = check_file(path, MESH_SUFFIXES)
    rules = NameRules() if rules is None else rules
    axes = AxisOptions("y") if axes is None else axes
    scene = _read(path)
    parts: list[ScenePart] = []
    unknown: list[str] = []
    instances: dict[str, int] = {}
    matched = 0
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds and paths carry no surfaces
        mesh = geom.copy()
        mesh.apply_transform(transform)
        mesh.vertices = axes.to_world(mesh.vertices)
        class_id, owner = None, node
        for name in [node, geom_name, *_ancestors(scene, node)]:
            class_id = rules.match(name)
            if class_id is not None:
                owner = name
                break
        if class_id is None and any(
            is_structure_name(n) for n in [node, geom_name, *_ancestors(scene, node)]
        ):
            matched += 1
            instance = instances.setdefault(owner, len(instances) + 1)
            parts += structure_parts(mesh, instance, node)
            continue
        if class_id is None:
            unknown.append(node)
            class_id = rules.unknown_class()
        else:
            matched += 1
        instance = instances.setdefault(owner, len(instances) + 1)
        parts.append(ScenePart(mesh, class_id, instance, kind_for(class_id, mesh), node))
    if not parts:
        raise SceneLoadError(
            f"{path}: contains no triangle geometry (no mesh with faces); nothing to load", "unreadable"
        )
    if matched == 0:
        raise SceneLoadError(
            f"{path}: has no labels: none of its {len(parts)} node names matched a class rule "
            f"(names: {sorted(unknown)[:20]}); name the nodes after their class or pass "
            f"rules=NameRules().with_rules({{'keyword': class_id}}), or scene_options={{'format': 'geometry'}} to "
            "classify by geometry",
            "unlabelled",
        )
    if unknown:
        target = "objects (11)" if rules.unknown == "objects" else "unknown (255, ignored)"
        message = (
            f"{path}: {len(unknown)} node names matched no class rule and became {target}: {sorted(unknown)}"
        )
        logger.warning(message)
        warnings.warn(message, UserWarning, stacklevel=3)
    lo = np.min([p.mesh.bounds[0] for p in parts], axis=0)
    hi = np.max([p.mesh.bounds[1] for p in parts], axis=0)
    check_plausible_size(np.stack([lo, hi]), path, axes.unit_scale)
    polygons, floor_z = floor_region(parts, path)
    return SemanticScene(
        parts=parts,
        floor_polygons=polygons,
        floor_z=floor_z,
        name=path.stem,
        metadata={
            "source": str(path),
            "up_axis": axes.up_axis,
            "unit_scale": axes.unit_scale,
            "unknown_names": sorted(unknown),
        },
    )
