"""Headless rendering of a :class:`~gpocc_env.scenes.SemanticScene`: RGB, z-depth and class labels.

One camera model (pinhole intrinsics, OpenCV camera-to-world poses) for all three images. The
scene is merged into a few draw batches (:mod:`gpocc_env.render.merge`), so a colour frame is a
handful of draw calls and the label frame one call per class.

- RGB: uint8. By default Lambertian shading by a fixed key light (``gl_scene.KEY_LIGHT_DIR``) plus an
  ambient term, baked into the vertex colours and drawn unlit (``RenderFlags.FLAT``): on a
  software GL the PBR fragment shader costs ~5x the whole frame. ``RenderConfig.lighting =
  "headlight"`` uses pyrender's PBR shader with a directional light that moves with the camera.
- Depth: z-depth in metres along the camera's optical axis, float32, 0 where nothing is hit
  (pyrender's linearisation of the depth buffer; docs/architecture.md §3 "Depth images"). Exact at
  pixel centres from the direct pass and from pyrender's label pass; with the pyrender backend and
  ``("rgb", "depth")`` alone it is read from the colour pass's multisampled buffer (one
  sub-sample: at a depth edge a pixel may carry the other side's depth).
- Labels: class ids, uint8, 0 (empty) where nothing is hit, 255 where a part of unknown class is
  hit. Never blended across class edges: the direct pass writes a ``flat``-interpolated class id
  to its own attachment; pyrender's ``SEG`` flag draws every class batch in a flat colour with
  multisampling off.

Two backends (``RenderConfig.backend``). ``"direct"`` (default, baked lighting): one raw-OpenGL
pass (:mod:`gpocc_env.render.direct`) draws all three images at once without multisampling; if it
cannot be created the renderer logs a warning and uses pyrender. ``"pyrender"`` (also used for
``lighting="headlight"``): the colour and the label pass each have their own GL context and scene
(:mod:`gl_scene` says why). Either is created lazily on the first render that needs it in the
calling process. A renderer inherited through ``fork`` is recognised by its process id and
rebuilt without touching the parent's context; a pickled renderer (``spawn``) carries only its
numpy geometry.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics, opencv_to_opengl_pose
from gpocc_env.render.config import RenderConfig
from gpocc_env.render.direct import DirectPass
from gpocc_env.render.gl_context import abandon_offscreen, create_offscreen, release_offscreen
from gpocc_env.render.gl_scene import build_color_scene, build_label_scene
from gpocc_env.render.merge import MergedScene, merge_scene
from gpocc_env.scenes.scene import SemanticScene
from gpocc_env.voxels.trace.gl import GLVoxelTrace
from gpocc_env.voxels.trace.spec import TraceSpec

logger = logging.getLogger(__name__)

RenderMode = Literal["rgb", "depth", "labels"]
RENDER_MODES: tuple[str, ...] = ("rgb", "depth", "labels")
PassKind = Literal["color", "labels"]


@dataclass(eq=False)
class RenderResult:
    """The images of one camera pose; a mode that was not requested is None.

    Attributes:
        rgb: ``[H, W, 3]`` uint8, lit colour.
        depth: ``[H, W]`` float32 z-depth, metres, 0 = no hit.
        labels: ``[H, W]`` uint8 class ids, 0 = no hit (empty), 255 = surface of unknown class.
    """

    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    labels: np.ndarray | None = None


@dataclass
class _Pass:
    """One GL context with its scene: the colour pass or the label pass."""

    offscreen: Any  # pyrender.OffscreenRenderer
    scene: Any  # pyrender.Scene
    camera_node: Any
    light_node: Any  # headlight, or None
    seg_node_map: dict[Any, np.ndarray] | None  # label pass only
    flags: int  # pyrender.RenderFlags of the pass


@dataclass
class _GLState:
    """The passes created so far, owned by the process that created them."""

    pid: int
    passes: dict[PassKind, _Pass]
    direct: DirectPass | None = None
    traces: list[GLVoxelTrace] = field(default_factory=list)


class SceneRenderer:
    """Renders RGB, depth and label images of one scene from OpenCV camera-to-world poses.

    Args:
        scene: The scene; its geometry is merged once here (no GL work).
        config: Camera and lighting; the default is 128 x 128, HFOV 90.

    Example:
        >>> with SceneRenderer(scene) as r:  # doctest: +SKIP
        ...     out = r.render(pose, modes=("rgb", "depth", "labels"))
    """

    def __init__(self, scene: SemanticScene, config: RenderConfig | None = None):
        self.config = config if config is not None else RenderConfig()
        self.scene_name = scene.name
        self._intrinsics = self.config.camera_intrinsics()
        self._merged = merge_scene(scene)
        self._gl: _GLState | None = None
        # Set when the direct path could not be created: every later frame uses pyrender.
        self._direct_failed = False
        # Moving geometry (set_dynamic_geometry): baked soup and a version the direct pass has uploaded.
        self._dynamic: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._dynamic_version = 0
        self._uploaded_version = 0

    # --- public API ---------------------------------------------------------------------------
    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The camera model of every image this renderer returns."""
        return self._intrinsics

    @property
    def backend(self) -> str:
        """The backend frames are drawn with now: ``"direct"`` or ``"pyrender"`` (after a fallback)."""
        return "direct" if self._wants_direct() else "pyrender"

    @property
    def merged(self) -> MergedScene:
        """The merged draw batches (numpy), e.g. for a bare-pyrender comparison."""
        return self._merged

    def voxel_trace(self, spec: TraceSpec) -> GLVoxelTrace | None:
        """A GL voxel trace in this process's direct pass (:mod:`gpocc_env.voxels.trace.gl`), or None (and a warning).

        None when the direct path is not in use or the context has no compute shaders; the caller
        then traces in numpy. The trace is released with the renderer's contexts.
        """
        direct = self._direct_pass() if self._wants_direct() else None
        if direct is None:
            return None
        try:
            trace = GLVoxelTrace(direct, self._intrinsics, spec)
        except Exception as err:
            logger.warning(
                "GL voxel trace unavailable for %r (%s: %s); tracing in numpy",
                self.scene_name,
                type(err).__name__,
                err,
            )
            return None
        self._state().traces.append(trace)
        return trace

    def set_dynamic_geometry(
        self,
        positions: np.ndarray,  # [3T, 3] world, three corners per triangle
        normals: np.ndarray,  # [3T, 3] world unit face normals
        colors: np.ndarray,  # [3T, 4] uint8 albedo RGBA
        class_ids: np.ndarray,  # [3T] uint8 class of every corner
    ) -> None:
        """Triangles drawn, unculled, with the scene in every later frame until the next call (moving actors).

        Shaded like the scene (baked key light). Direct backend only: the pyrender path raises at
        the next :meth:`render`. Pass empty arrays to clear.
        """
        from gpocc_env.render.gl_scene import baked_colors

        positions = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
        if not (len(normals) == len(colors) == len(class_ids) == len(positions)) or len(positions) % 3:
            raise ValueError(
                "SceneRenderer.set_dynamic_geometry: need 3T positions, normals, colors and class ids"
            )
        baked = baked_colors(np.asarray(colors, dtype=np.uint8), np.asarray(normals), self.config.ambient)
        self._dynamic = (positions, baked, np.asarray(class_ids, dtype=np.float32))
        self._dynamic_version += 1

    def render(
        self,
        cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
        modes: Sequence[RenderMode] = ("rgb", "depth"),
        trace: GLVoxelTrace | None = None,
    ) -> RenderResult:
        """Render the requested images from one pose.

        Args:
            cam_to_world: ``[4, 4]`` camera-to-world pose, OpenCV camera (x right, y down, z forward).
            modes: Any subset of ``"rgb"``, ``"depth"``, ``"labels"``; non-empty unless ``trace`` is given.
            trace: A trace from :meth:`voxel_trace`: the frame is traced on the GL side right after the draw.

        Returns:
            A :class:`RenderResult` with the requested images filled in.

        Raises:
            ValueError: Bad pose or unknown mode.
            RuntimeError: ``trace`` while the direct path is not in use, or a trace of another renderer.
        """
        want = _check_modes(modes, allow_empty=trace is not None)
        gl_pose = opencv_to_opengl_pose(_check_pose(cam_to_world))
        direct = self._direct_pass() if self._wants_direct() else None
        if trace is not None and (direct is None or trace.direct is not direct):
            raise RuntimeError(
                "SceneRenderer.render: the trace belongs to another (or no longer used) direct pass"
            )
        if self._dynamic is not None and direct is None:
            raise RuntimeError(
                "SceneRenderer.render: dynamic geometry needs the direct backend (EGL, baked lighting)"
            )
        if (
            direct is not None
            and self._uploaded_version != self._dynamic_version
            and self._dynamic is not None
        ):
            direct.set_dynamic(*self._dynamic)
            self._uploaded_version = self._dynamic_version
        if direct is not None:
            rgb, depth, labels = direct.draw(gl_pose, "rgb" in want, "depth" in want, "labels" in want)
            if trace is not None:
                trace.trace_drawn(cam_to_world)
            return RenderResult(rgb=rgb, depth=depth, labels=labels)
        result = RenderResult()
        # Depth comes from the single-sampled label pass whenever that pass runs (exact at pixel
        # centres, consistent with the labels); with rgb + depth alone it comes from the colour
        # pass, whose 4x multisampled depth is read from one sub-sample (off-centre by < 0.5 px).
        label_pass = "labels" in want or "rgb" not in want
        if "rgb" in want:
            color, depth = self._draw("color", gl_pose)
            result.rgb = np.ascontiguousarray(color)
            if "depth" in want and not label_pass:
                result.depth = np.ascontiguousarray(depth)
        if label_pass:
            seg, depth = self._draw("labels", gl_pose)
            if "labels" in want:
                result.labels = np.ascontiguousarray(seg[..., 0])
            if "depth" in want:
                result.depth = np.ascontiguousarray(depth)
        return result

    def render_batch(
        self,
        poses: Sequence[np.ndarray],  # each [4, 4] OpenCV camera to world
        modes: Sequence[RenderMode] = ("rgb", "depth"),
    ) -> list[RenderResult]:
        """:meth:`render` for several poses, in order (the same GL contexts)."""
        return [self.render(p, modes) for p in poses]

    def close(self) -> None:
        """Release the GL contexts (safe to call twice; a later :meth:`render` creates new ones)."""
        gl, self._gl = self._gl, None
        if gl is None:
            return
        mine = gl.pid == os.getpid()
        for trace in gl.traces:
            if mine:
                trace.release()
        for p in gl.passes.values():
            (release_offscreen if mine else abandon_offscreen)(p.offscreen)
        if gl.direct is not None:
            (gl.direct.release if mine else gl.direct.abandon)()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # pyrender's own destructor would eglTerminate the display shared with every other
        # renderer of the process, and an inherited (forked) context must not be touched at all:
        # release ours the safe way, abandon a foreign one.
        with contextlib.suppress(Exception):  # at interpreter shutdown GL or logging may be gone
            self.close()

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_gl"] = None  # GL objects never cross a process boundary
        return state

    # --- internals ----------------------------------------------------------------------------
    def _wants_direct(self) -> bool:
        return self.config.backend == "direct" and self.config.lighting == "baked" and not self._direct_failed

    def _state(self) -> _GLState:
        """This process's GL state; one inherited through fork is abandoned, never called into."""
        gl = self._gl
        pid = os.getpid()
        if gl is not None and gl.pid != pid:
            logger.debug(
                "renderer of %r inherited by process %d; creating new contexts", self.scene_name, pid
            )
            for p in gl.passes.values():
                abandon_offscreen(p.offscreen)
            if gl.direct is not None:
                gl.direct.abandon()
            gl = None
        if gl is None:
            gl = self._gl = _GLState(pid, {})
        return gl

    def _direct_pass(self) -> DirectPass | None:
        """The direct pass of this process, created on first use; None (and a warning) if it fails."""
        gl = self._state()
        if gl.direct is None:
            self._uploaded_version = 0
            try:
                gl.direct = DirectPass(self._merged, self.config, self._intrinsics)
            except Exception as err:
                self._direct_failed = True
                logger.warning(
                    "direct render path unavailable for %r (%s: %s); using the pyrender path",
                    self.scene_name,
                    type(err).__name__,
                    err,
                )
                return None
            logger.debug(
                "direct pass for %r: %d triangles in %d batches",
                self.scene_name,
                self._merged.num_triangles,
                len(self._merged.color_batches),
            )
        return gl.direct

    def _pass(self, kind: PassKind) -> _Pass:
        """The ``"color"`` or ``"labels"`` pass of this process, created on first use."""
        gl = self._state()
        if kind not in gl.passes:
            gl.passes[kind] = self._create_pass(kind)
        return gl.passes[kind]

    def _create_pass(self, kind: PassKind) -> _Pass:
        import pyrender

        cfg = self.config
        offscreen = create_offscreen(
            self._intrinsics.width, self._intrinsics.height, cfg.platform, cfg.llvmpipe_threads
        )
        flags = pyrender.RenderFlags
        if kind == "color":
            scene, camera_node, light_node = build_color_scene(self._merged, cfg)
            rgb_flags = flags.FLAT if cfg.lighting == "baked" else flags.NONE
            logger.debug(
                "colour pass for %r: %d triangles in %d batches",
                self.scene_name,
                self._merged.num_triangles,
                len(self._merged.color_batches),
            )
            return _Pass(offscreen, scene, camera_node, light_node, None, rgb_flags)
        scene, camera_node, seg_node_map = build_label_scene(self._merged, cfg)
        return _Pass(offscreen, scene, camera_node, None, seg_node_map, flags.SEG)

    def _draw(self, kind: PassKind, gl_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self._pass(kind)
        p.scene.set_pose(p.camera_node, gl_pose)
        if p.light_node is not None:
            p.scene.set_pose(p.light_node, gl_pose)
        return p.offscreen.render(p.scene, flags=p.flags, seg_node_map=p.seg_node_map)


_EYE3 = np.eye(3)


def _check_modes(modes: Sequence[RenderMode], allow_empty: bool = False) -> set[str]:
    if isinstance(modes, str):
        raise ValueError(f"SceneRenderer.render: modes must be a sequence of modes, got the string {modes!r}")
    want = set(modes)
    bad = want - set(RENDER_MODES)
    if bad or not (want or allow_empty):
        raise ValueError(
            f"SceneRenderer.render: modes must be a non-empty subset of {RENDER_MODES}, got {modes!r}"
        )
    return want


def _check_pose(cam_to_world: np.ndarray) -> np.ndarray:
    pose = np.asarray(cam_to_world, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(
            f"SceneRenderer.render: cam_to_world must be a finite 4x4 matrix, got shape {pose.shape}"
        )
    rot = pose[:3, :3]
    # Plain max-abs tests: np.allclose costs ~30 us, a tenth of a frame's Python on this CPU.
    if np.abs(rot @ rot.T - _EYE3).max() > 1e-4 or np.linalg.det(rot) < 0:
        raise ValueError(
            "SceneRenderer.render: cam_to_world[:3, :3] must be a rotation (orthonormal, det +1)"
        )
    return pose
