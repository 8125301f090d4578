"""The pyrender scenes a renderer draws: one for colour, one for labels (each in its own context).

Two scenes in two GL contexts, not one: pyrender's renderer re-uploads every mesh missing from the
scene it is handed, and walks (and depth-sorts) every mesh node of that scene per frame, visible or
not. Keeping the label meshes out of the colour scene makes the colour pass exactly a bare
pyrender render of the merged colour batches.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gpocc_env.render.config import RenderConfig
from gpocc_env.render.merge import MergedScene

# Direction towards the baked key light (world, z up): faces of each orientation get a distinct shade.
KEY_LIGHT_DIR: np.ndarray = np.array([0.5, 0.3, 0.8]) / np.linalg.norm([0.5, 0.3, 0.8])


def baked_colors(
    colors: np.ndarray,  # [N, 4] uint8 albedo RGBA
    normals: np.ndarray,  # [N, 3] world unit normals
    ambient: float,
    light_dir: tuple[float, float, float] | None = None,
    strength: float = 1.0,
) -> np.ndarray:
    """Albedo shaded by ``ambient + (1 - ambient) * strength * |n . l|`` (two-sided), ``[N, 4]`` uint8.

    ``l`` is ``light_dir`` (unit, world) or :data:`KEY_LIGHT_DIR`; the shade is clipped to 1 only when
    ``strength`` exceeds 1, so the default shading is unchanged bit for bit.
    """
    direction = KEY_LIGHT_DIR if light_dir is None else np.asarray(light_dir, dtype=np.float64)
    diffuse = np.abs(normals.astype(np.float64) @ direction)
    if strength != 1.0:
        diffuse = diffuse * strength
    shade = ambient + (1.0 - ambient) * diffuse
    if strength > 1.0:
        shade = np.minimum(shade, 1.0)
    out = colors.copy()
    out[:, :3] = np.clip(np.rint(colors[:, :3] * shade[:, None]), 0, 255).astype(np.uint8)
    return out


def _camera(config: RenderConfig) -> Any:
    import pyrender

    intr = config.camera_intrinsics()
    # pyrender's IntrinsicsCamera measures cy from the image top, like ours (checked by a test).
    return pyrender.IntrinsicsCamera(
        fx=intr.fx, fy=intr.fy, cx=intr.cx, cy=intr.cy, znear=config.znear, zfar=config.zfar
    )


def build_color_scene(merged: MergedScene, config: RenderConfig) -> tuple[Any, Any, Any]:
    """The colour scene: merged colour batches, camera, and (``lighting="headlight"``) a headlight.

    Returns:
        ``(scene, camera_node, light_node)``; ``light_node`` is None with baked lighting, whose
        unlit pass ignores lights.
    """
    import pyrender

    a = config.ambient
    baked = config.lighting == "baked"
    scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0], ambient_light=[a, a, a])
    for batch in merged.color_batches:
        texture = None
        if batch.texture is not None:
            channels = "RGBA" if batch.texture.shape[-1] == 4 else "RGB"
            texture = pyrender.Texture(source=batch.texture, source_channels=channels)
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0],
            baseColorTexture=texture,
            metallicFactor=0.0,
            roughnessFactor=1.0,
            alphaMode="OPAQUE",
            doubleSided=True,  # shells are seen from both sides; the voxel ground truth ignores winding
        )
        prim = pyrender.Primitive(
            positions=batch.positions,
            normals=batch.normals,
            color_0=baked_colors(
                batch.colors, batch.normals, a, config.key_light_dir, config.key_light_strength
            )
            if baked
            else batch.colors,
            texcoord_0=batch.texcoords,
            material=material,
        )
        scene.add(pyrender.Mesh([prim]))
    camera_node = scene.add(_camera(config), pose=np.eye(4))
    light_node = None
    if not baked:
        light = pyrender.DirectionalLight(color=np.ones(3), intensity=config.light_intensity)
        light_node = scene.add(light, pose=np.eye(4))
    return scene, camera_node, light_node


def build_label_scene(merged: MergedScene, config: RenderConfig) -> tuple[Any, Any, dict[Any, np.ndarray]]:
    """The label scene: one mesh per class and the camera.

    Returns:
        ``(scene, camera_node, seg_node_map)``; the map gives each class node the colour
        ``(class_id, 0, 0)``: the ``SEG`` pass writes it unblended, so the red channel is the id.
    """
    import pyrender

    scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0])
    seg_node_map: dict[Any, np.ndarray] = {}
    for batch in merged.label_batches:
        material = pyrender.MetallicRoughnessMaterial(doubleSided=True, alphaMode="OPAQUE")
        prim = pyrender.Primitive(positions=batch.vertices, indices=batch.faces, material=material)
        node = scene.add(pyrender.Mesh([prim]))
        seg_node_map[node] = np.array([batch.class_id, 0, 0], dtype=np.float64)
    camera_node = scene.add(_camera(config), pose=np.eye(4))
    return scene, camera_node, seg_node_map
