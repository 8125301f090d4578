"""Saving and loading a :class:`SemanticScene`: one GLB with every part as a named node, plus a
small JSON sidecar ``<stem>.json`` with what glTF cannot hold (classes, instances, kinds, floor).

The GLB follows glTF's y-up convention, so it opens upright in any viewer: world (x, y, z) with z up
is written as (x, z, -y) and read back as (x, -z, y). Both are exact (a permutation and a sign), so
a round trip preserves every vertex bit for bit; vertex colours (uint8) and textures (PNG) are
lossless too. Saving is deterministic: the same scene gives the same bytes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.core.files import atomic_write_bytes, atomic_write_text
from gpocc_env.scenes.errors import SceneLoadError
from gpocc_env.scenes.scene import ScenePart, SemanticScene

FORMAT_NAME = "gpocc-semantic-scene"
FORMAT_VERSION = 1

# World (z up) -> glTF (y up): (x, y, z) -> (x, z, -y); the inverse is its transpose.
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _paths(path: str | Path) -> tuple[Path, Path]:
    """``(glb, sidecar)`` for a path given as ``x.glb``, ``x.json`` or ``x``."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix.lower() in (".glb", ".json") else path
    return stem.with_suffix(".glb"), stem.with_suffix(".json")


def _node_name(index: int, part: ScenePart) -> str:
    return f"{index:04d}_{part.name}" if part.name else f"{index:04d}"


def _jsonable(value: object) -> object:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple | set):
        return list(value)
    raise TypeError(
        f"save_scene: metadata value {value!r} of type {type(value).__name__} is not JSON-serialisable"
    )


def _rotated(mesh: trimesh.Trimesh, rotation: np.ndarray) -> trimesh.Trimesh:
    """Copy of ``mesh`` with vertices multiplied by a signed permutation ``rotation`` (exact)."""
    out = mesh.copy()
    # A signed permutation: select columns and flip signs instead of a matmul, so no rounding.
    perm = np.argmax(np.abs(rotation), axis=1)
    sign = rotation[np.arange(3), perm]
    out.vertices = np.asarray(mesh.vertices)[:, perm] * sign
    return out


def _share_texture(mesh: trimesh.Trimesh, images: dict[str, object]) -> None:
    """Make parts whose textures have equal pixels use one image object, as they did when saved
    (the GLB stores each image once, trimesh's loader gives every mesh its own copy); the renderer
    batches parts by texture image."""
    material = getattr(mesh.visual, "material", None)
    image = getattr(material, "baseColorTexture", None)
    if image is None or not hasattr(image, "tobytes"):
        return
    key = hashlib.sha256(image.tobytes() + repr((image.size, image.mode)).encode()).hexdigest()
    material.baseColorTexture = images.setdefault(key, image)


def save_scene(scene: SemanticScene, path: str | Path) -> tuple[Path, Path]:
    """Write ``scene`` to ``<stem>.glb`` and ``<stem>.json``.

    Both files are encoded first and then each written atomically (a temporary file, then
    ``os.replace``), the GLB before the sidecar: a killed save leaves the earlier files or a new GLB
    whose sidecar still names the old parts, which :func:`load_scene` reports, never a truncated file.

    Args:
        scene: The scene to save.
        path: ``<stem>``, ``<stem>.glb`` or ``<stem>.json``; parent folders are created.

    Returns:
        The GLB and sidecar paths.
    """
    glb_path, json_path = _paths(path)
    glb_path.parent.mkdir(parents=True, exist_ok=True)
    export = trimesh.Scene()
    parts = []
    for i, part in enumerate(scene.parts):
        node = _node_name(i, part)
        export.add_geometry(_rotated(part.mesh, Z_UP_TO_Y_UP), node_name=node, geom_name=node)
        parts.append(
            {
                "node": node,
                "class_id": part.class_id,
                "instance_id": part.instance_id,
                "kind": part.kind,
                "name": part.name,
            }
        )
    glb = export.export(file_type="glb")
    sidecar = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "name": scene.name,
        "glb": glb_path.name,
        "up_axis_in_glb": "y",
        "floor_z": float(scene.floor_z),
        "floor_polygons": [np.asarray(p, dtype=np.float64).tolist() for p in scene.floor_polygons],
        "metadata": scene.metadata,
        "parts": parts,
    }
    text = json.dumps(sidecar, indent=1, default=_jsonable) + "\n"
    atomic_write_bytes(glb_path, glb)
    atomic_write_text(json_path, text)
    return glb_path, json_path


def read_sidecar(json_path: Path) -> dict:
    """Parse and check a sidecar; raises :class:`SceneLoadError` naming the file and the fix."""
    if not json_path.exists():
        raise SceneLoadError(
            f"{json_path}: scene sidecar not found; a scene saved by save_scene() has <stem>.glb and "
            f"<stem>.json side by side. For a GLB / OBJ / PLY made elsewhere use load_scene_file()."
        )
    try:
        sidecar = json.loads(json_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise SceneLoadError(f"{json_path}: cannot parse the scene sidecar as JSON ({err})") from err
    if not isinstance(sidecar, dict) or sidecar.get("format") != FORMAT_NAME:
        raise SceneLoadError(
            f"{json_path}: not a {FORMAT_NAME} sidecar (its 'format' field is missing or wrong)"
        )
    if sidecar.get("version") != FORMAT_VERSION:
        raise SceneLoadError(
            f"{json_path}: sidecar format version {sidecar.get('version')!r} is not supported (this code reads "
            f"version {FORMAT_VERSION}); re-save the scene with this version of gpocc_env"
        )
    for key in ("parts", "floor_polygons", "floor_z", "name"):
        if key not in sidecar:
            raise SceneLoadError(f"{json_path}: sidecar lacks the field {key!r}")
    return sidecar


def load_scene(path: str | Path) -> SemanticScene:
    """Load a scene written by :func:`save_scene` (give ``<stem>``, ``.glb`` or ``.json``).

    Raises:
        SceneLoadError: The sidecar is missing, of another format version, or does not match the GLB
            (part count or node names).
    """
    glb_path, json_path = _paths(path)
    sidecar = read_sidecar(json_path)
    glb_path = json_path.parent / sidecar.get("glb", glb_path.name)
    if not glb_path.exists():
        raise SceneLoadError(f"{glb_path}: the GLB named by the sidecar {json_path} does not exist")
    try:
        loaded = trimesh.load(str(glb_path), file_type="glb", force="scene", process=False)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise SceneLoadError(f"{glb_path}: cannot read the GLB ({type(err).__name__}: {err})") from err
    nodes = {node: loaded.graph[node] for node in loaded.graph.nodes_geometry}
    if len(nodes) != len(sidecar["parts"]):
        raise SceneLoadError(
            f"{glb_path}: holds {len(nodes)} mesh nodes but its sidecar {json_path.name} lists "
            f"{len(sidecar['parts'])} parts; the two files do not belong together (re-save the scene)"
        )
    y_up_to_z_up = Z_UP_TO_Y_UP.T
    images: dict[str, object] = {}
    parts = []
    for entry in sidecar["parts"]:
        if entry["node"] not in nodes:
            raise SceneLoadError(
                f"{glb_path}: has no node named {entry['node']!r} listed in {json_path.name}"
            )
        transform, geom_name = nodes[entry["node"]]
        mesh = loaded.geometry[geom_name].copy()
        if not np.allclose(transform, np.eye(4)):
            mesh.apply_transform(transform)
        mesh = _rotated(mesh, y_up_to_z_up)
        _share_texture(mesh, images)
        parts.append(
            ScenePart(
                mesh,
                int(entry["class_id"]),
                int(entry["instance_id"]),
                entry["kind"],
                entry.get("name", ""),
            )
        )
    return SemanticScene(
        parts=parts,
        floor_polygons=[np.asarray(p, dtype=np.float64) for p in sidecar["floor_polygons"]],
        floor_z=float(sidecar["floor_z"]),
        name=str(sidecar["name"]),
        metadata=dict(sidecar.get("metadata", {})),
    )
