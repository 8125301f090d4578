"""Merge a scene's parts into a handful of draw batches (one per material kind, one per class).

Rendering speed is dominated by per-draw-call overhead in pyrender's Python loop, not by triangle
count, so every vertex-coloured part goes into one batch, every group of parts sharing a texture
image into one batch, and (for the label pass) every class into one batch. The batches are plain
numpy arrays: they pickle into worker processes and are turned into GL objects lazily there.

Shading is flat: vertices are unshared per triangle and carry the face normal, which is what the
procedural scenes (boxes, slabs, prisms) look like and keeps face colours exact.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass

import numpy as np
import trimesh
from PIL import Image

from gpocc_env.scenes.scene import ScenePart, SemanticScene

logger = logging.getLogger(__name__)

DEFAULT_RGBA: tuple[int, int, int, int] = (160, 160, 160, 255)


@dataclass(eq=False)
class ColorBatch:
    """Triangle soup with flat normals and per-vertex colours (and optionally one texture).

    Attributes:
        positions: ``[3T, 3]`` float32 world vertices, three per triangle.
        normals: ``[3T, 3]`` float32 world face normals, repeated per corner.
        colors: ``[3T, 4]`` uint8 RGBA (multiplied with the texture when there is one).
        texcoords: ``[3T, 2]`` float32 UVs, or None for untextured batches.
        texture: ``[h, w, 3|4]`` uint8 image, or None.
        class_ids: ``[3T]`` uint8 class id of every corner (the direct path's label attachment), or
            None for batches built without it.
    """

    positions: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    texcoords: np.ndarray | None = None
    texture: np.ndarray | None = None
    class_ids: np.ndarray | None = None

    @property
    def num_triangles(self) -> int:
        return len(self.positions) // 3


@dataclass(eq=False)
class LabelBatch:
    """Indexed triangles of every part of one class, in both windings (the label pass needs positions only).

    Attributes:
        class_id: Class of all triangles (1..11 or 255).
        vertices: ``[V, 3]`` float32 world.
        faces: ``[T, 3]`` uint32 indices into ``vertices``.
    """

    class_id: int
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(eq=False)
class MergedScene:
    """Everything the renderer draws: the colour batches and the per-class label batches."""

    color_batches: list[ColorBatch]
    label_batches: list[LabelBatch]

    @property
    def num_triangles(self) -> int:
        return sum(b.num_triangles for b in self.color_batches)


def _corner_colors(mesh: trimesh.Trimesh) -> np.ndarray:
    """``[3T, 4]`` uint8 colour of every triangle corner (vertex, face or material colour)."""
    visual = mesh.visual
    faces = mesh.faces
    kind = visual.kind if visual is not None and visual.defined else None
    if kind == "vertex":
        return np.asarray(visual.vertex_colors, dtype=np.uint8)[faces].reshape(-1, 4)
    if kind == "face":
        return np.repeat(np.asarray(visual.face_colors, dtype=np.uint8), 3, axis=0)
    if kind == "texture":
        main = getattr(visual.material, "main_color", None)
        rgba = np.asarray(main if main is not None else DEFAULT_RGBA, dtype=np.uint8).reshape(-1)[:4]
        return np.tile(rgba, (3 * len(faces), 1))
    return np.tile(np.asarray(DEFAULT_RGBA, dtype=np.uint8), (3 * len(faces), 1))


def _soup(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """Unshared corner positions ``[3T, 3]`` and repeated face normals ``[3T, 3]`` (float32)."""
    positions = np.asarray(mesh.vertices, dtype=np.float32)[mesh.faces].reshape(-1, 3)
    normals = np.repeat(np.asarray(mesh.face_normals, dtype=np.float32), 3, axis=0)
    return positions, normals


def _concat_color(parts: list[tuple[np.ndarray, ...]], texture: np.ndarray | None) -> ColorBatch:
    pos = np.concatenate([p[0] for p in parts])
    nrm = np.concatenate([p[1] for p in parts])
    col = np.concatenate([p[2] for p in parts])
    uv = np.concatenate([p[3] for p in parts]).astype(np.float32) if texture is not None else None
    cls = np.concatenate([p[-1] for p in parts]).astype(np.uint8)
    col[:, 3] = 255  # opaque: pyrender would otherwise sort and blend (slow, and not what a scan looks like)
    return ColorBatch(positions=pos, normals=nrm, colors=col, texcoords=uv, texture=texture, class_ids=cls)


def merge_scene(scene: SemanticScene) -> MergedScene:
    """Group the parts of ``scene`` into colour batches (by material kind) and label batches (by class).

    Returns:
        The merged geometry; the colour batches hold one untextured batch plus one per distinct
        texture image, the label batches one per class present.
    """
    plain: list[tuple[np.ndarray, ...]] = []
    # Each part: (positions, normals, colours[, uvs], class ids), the class ids always last.
    textured: dict[str, tuple[np.ndarray, list[tuple[np.ndarray, ...]]]] = {}
    by_class: dict[int, list[trimesh.Trimesh]] = {}
    for part in scene.parts:
        mesh = part.mesh
        by_class.setdefault(part.class_id, []).append(mesh)
        pos, nrm = _soup(mesh)
        col = _corner_colors(mesh)
        tex = _texture_of(part)
        cls = np.full(len(pos), part.class_id, dtype=np.uint8)
        if tex is None:
            plain.append((pos, nrm, col, cls))
            continue
        image, uv = tex
        image = _texture_array(image)
        # Group by content, not object: loaded files often give every part its own copy of an image.
        key = hashlib.sha1(image.tobytes() + str(image.shape).encode()).hexdigest()
        textured.setdefault(key, (image, []))[1].append((pos, nrm, col, uv, cls))
    batches: list[ColorBatch] = []
    if plain:
        batches.append(_concat_color(plain, None))
    for image, group in textured.values():
        # Textures multiply vertex colours in the shader: use white so the image shows as authored.
        group = [(p, n, np.full_like(c, 255), uv, k) for p, n, c, uv, k in group]
        batches.append(_concat_color(group, image))
    labels = [_merge_indexed(cid, meshes) for cid, meshes in sorted(by_class.items())]
    logger.debug(
        "merged %d parts into %d colour batches and %d label batches",
        len(scene.parts),
        len(batches),
        len(labels),
    )
    return MergedScene(color_batches=batches, label_batches=labels)


def _texture_of(part: ScenePart) -> tuple[object, np.ndarray] | None:
    """``(image object, [3T, 2] corner UVs)`` of a textured part, or None."""
    visual = part.mesh.visual
    if visual is None or visual.kind != "texture" or getattr(visual, "uv", None) is None:
        return None
    mat = visual.material
    image = getattr(mat, "image", None)
    if image is None:
        image = getattr(mat, "baseColorTexture", None)
    if image is None:
        return None
    uv = np.asarray(visual.uv, dtype=np.float32)
    if len(uv) != len(part.mesh.vertices):
        logger.warning(
            "part %r: %d UVs for %d vertices; drawn untextured", part.name, len(uv), len(part.mesh.vertices)
        )
        return None
    return image, uv[part.mesh.faces].reshape(-1, 2)


def _texture_array(image: object) -> np.ndarray:
    img = image
    if isinstance(img, Image.Image):
        img = img.convert("RGBA" if img.mode in ("RGBA", "LA", "P") else "RGB")
    arr = np.asarray(img)
    if arr.dtype != np.uint8:
        scale = 255.0 if arr.max() <= 1.0 else 1.0
        arr = np.clip(arr.astype(np.float64) * scale, 0, 255).astype(np.uint8)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=-1)
    return np.ascontiguousarray(arr)


def _merge_indexed(class_id: int, meshes: list[trimesh.Trimesh]) -> LabelBatch:
    verts, faces, offset = [], [], 0
    for m in meshes:
        verts.append(np.asarray(m.vertices, dtype=np.float32))
        faces.append(np.asarray(m.faces, dtype=np.int64) + offset)
        offset += len(m.vertices)
    f = np.concatenate(faces)
    # pyrender culls back faces in its SEG and DEPTH_ONLY passes whatever the material says, so the
    # label batch carries every triangle in both windings: a surface is labelled from either side.
    f = np.concatenate([f, f[:, ::-1]])
    return LabelBatch(class_id, np.concatenate(verts), f.astype(np.uint32))
