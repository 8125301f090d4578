"""The frame trace on the GL side: what a drawn frame observed, in two compute-shader dispatches.

The env's per-step perception work (coverage and the oracle mapper, traced in numpy by
:mod:`.reference`) costs ~3 ms of numpy per 128 x 128 frame on this project's CPU, twice the frame's
draw. This module runs the same trace on Mesa's llvmpipe (JIT-compiled, SIMD, multi-threaded), on
the depth and label textures the direct pass (:mod:`gpocc_env.render.direct`) has just drawn, so nothing is read
back for it. The first dispatch runs one invocation per pixel, which

- back-projects the pixel's z-depth to a world point (0 = no hit: nothing), marks its scene-grid
  voxel observed (the point moved by ``hit_snap_m`` along +x, +y, +z first, as the numpy trace);
- gives the voxel a class: the rendered label (``label_source="image"``) or the voxelised ground
  truth (``"ground_truth"``) when it is a class (1..11). A voxel keeps the highest-priority class
  any pixel of any frame hit it with, the voxelizer's rule (:mod:`gpocc_env.voxels.priority`):
  deterministic whatever order the GPU writes in, and monotone, so that the atomic max that
  stores ``rank << 8 | class`` runs only when a voxel's class goes up;
- marks the explored-floor cell under the point when it lies in the coverage height band;

and the second one invocation per ``pixel_stride``-th pixel in u and v, which walks the free-space
samples of :func:`~gpocc_env.voxels.trace.raycast.cast_frame` (every ``free_step_m`` up to
``free_margin_m`` before the hit) and marks them observed.

Counters of newly observed voxels and newly explored floor cells are kept with atomics (a cell
counts on its 0 -> 1 transition), so coverage needs an 8-byte read per step; column rasters
(observed anywhere in the column; a class in the agent's height band) serve the ``map`` observation
with a ``[X, Y]`` read. The 3D state is read back only on request (metrics, drawing).

The numpy trace (:class:`~.reference.NumpyVoxelTrace`) stays the reference:
``tests/gpocc_env/voxels/test_trace.py`` compares both on rendered frames.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.classes import NUM_CLASSES
from gpocc_env.core.frame import Frame
from gpocc_env.voxels.priority import priority_rank
from gpocc_env.voxels.trace.spec import TraceSpec

if TYPE_CHECKING:
    from gpocc_env.render.direct import DirectPass

_LABEL_SOURCE_CODE = {  # TraceSpec.label_source -> the shader's code
    "none": 0,
    "image": 1,
    "ground_truth": 2,
}
_NON_FLOOR = 2  # explored raster: cells outside the floor start here, so their 0 -> 1 never counts
_GROUP = 8  # local work-group size in u and v

_COMPUTE_SHADER = """#version 430
// FREE_PASS 0: one invocation per pixel (hits); 1: one per stride-th pixel in u and v (free space).
#define FREE_PASS %(free_pass)d
layout(local_size_x = %(group)d, local_size_y = %(group)d) in;
layout(binding = 1) uniform sampler2D depth_tex;   // R32F z-depth, metres, 0 = no hit
layout(binding = 2) uniform sampler2D color_tex;   // RGBA8, alpha = class id / 255
// Flat C-order indices, (i * Y + j) * Z + k for voxels, i * NY + j for the floor / columns.
layout(std430, binding = 0) buffer Counts { uint n_observed; uint n_explored; };
layout(std430, binding = 1) buffer Observed { uint observed[]; };  // 1 = observed
layout(std430, binding = 2) buffer Labels { uint labels[]; };      // priority rank << 8 | class
layout(std430, binding = 3) buffer Explored { uint explored[]; };  // 0 unexplored floor, 1 explored
layout(std430, binding = 4) buffer Columns { uint columns[]; };    // bit 0 observed, bit 1 occupied in band
layout(std430, binding = 5) readonly buffer Truth { uint truth[]; };  // ground-truth classes, 4 per uint

uniform mat3 cam_rot;       // OpenCV camera to world
uniform vec3 cam_pos;       // world, metres
uniform vec4 intr;          // fx, fy, cx, cy (pixels)
uniform ivec2 image_size;   // W, H
uniform vec3 grid_origin;   // world corner of voxel (0, 0, 0)
uniform float voxel;
uniform ivec3 grid_dims;    // X, Y, Z
uniform float hit_snap;
uniform int stride;
uniform float free_step;
uniform float free_margin;
uniform vec2 floor_origin;  // world xy of the floor raster's corner
uniform float floor_cell;
uniform ivec2 floor_dims;   // NX, NY
uniform vec2 floor_band;    // world z range of points that explore the floor
uniform ivec2 band;         // voxel layers [k_lo, k_hi) of the map's obstacle band
uniform int label_source;   // 0 none, 1 rendered labels, 2 ground truth
uniform uint rank_of[%(num_classes)d];  // priority rank of each class id (gpocc_env.voxels.priority)

bool inside(ivec3 v) {
    return all(greaterThanEqual(v, ivec3(0))) && all(lessThan(v, grid_dims));
}

// The plain loads first: after the first frames most voxels are already set, and an atomic costs
// far more than a load on llvmpipe. The atomic then decides (and counts) the 0 -> 1 transition.
void mark(ivec3 v) {  // v inside the grid
    int idx = (v.x * grid_dims.y + v.y) * grid_dims.z + v.z;
    if (observed[idx] == 0u && atomicExchange(observed[idx], 1u) == 0u) {
        atomicAdd(n_observed, 1u);
        int col = v.x * grid_dims.y + v.y;
        if ((columns[col] & 1u) == 0u) atomicOr(columns[col], 1u);
    }
}

void main() {
    ivec2 px = ivec2(gl_GlobalInvocationID.xy);
#if FREE_PASS
    px = px * stride + stride / 2;
#endif
    if (px.x >= image_size.x || px.y >= image_size.y) return;
    float z = texelFetch(depth_tex, px, 0).r;
    if (!(z > 0.0)) return;
    vec3 ray = vec3((float(px.x) + 0.5 - intr.z) / intr.x, (float(px.y) + 0.5 - intr.w) / intr.y, 1.0);
#if FREE_PASS
    float norm = length(ray);
    float free_len = z * norm - free_margin;
    if (!(free_len > 0.0)) return;
    int count = max(int(ceil(free_len / free_step - 0.5)), 0);
    vec3 dir_g = cam_rot * (ray / norm) / voxel;
    vec3 c0 = (cam_pos - grid_origin) / voxel;
    for (int k = 0; k < count; ++k) {
        ivec3 w = ivec3(floor(c0 + dir_g * ((float(k) + 0.5) * free_step)));
        if (inside(w)) mark(w);
    }
#else
    vec3 p = cam_pos + cam_rot * (ray * z);
    ivec3 v = ivec3(floor((p + vec3(hit_snap) - grid_origin) / voxel));
    if (inside(v)) {
        mark(v);
        uint label = 0u;
        if (label_source == 1) {
            label = uint(texelFetch(color_tex, px, 0).a * 255.0 + 0.5);
        } else if (label_source == 2) {
            int idx = (v.x * grid_dims.y + v.y) * grid_dims.z + v.z;
            label = (truth[idx >> 2] >> (8 * (idx & 3))) & 0xFFu;
        }
        if (label > 0u && label < %(num_classes)du) {
            int idx = (v.x * grid_dims.y + v.y) * grid_dims.z + v.z;
            uint value = (rank_of[label] << 8) | label;
            if (labels[idx] < value) atomicMax(labels[idx], value);
            int col = v.x * grid_dims.y + v.y;
            if (v.z >= band.x && v.z < band.y && (columns[col] & 2u) == 0u) atomicOr(columns[col], 2u);
        }
    }
    if (p.z >= floor_band.x && p.z <= floor_band.y) {
        ivec2 c = ivec2(floor((p.xy - floor_origin) / floor_cell));
        if (all(greaterThanEqual(c, ivec2(0))) && all(lessThan(c, floor_dims))) {
            int cell = c.x * floor_dims.y + c.y;
            if (explored[cell] == 0u && atomicExchange(explored[cell], 1u) == 0u) atomicAdd(n_explored, 1u);
        }
    }
#endif
}
"""


class GLVoxelTrace:
    """:class:`~.spec.VoxelTrace` in GL: the trace's state (storage buffers, counters, programs) in a :class:`DirectPass`'s context.

    Args:
        direct: The pass whose attachments are traced (and whose context owns everything here).
        intrinsics: The pass's camera.
        spec: What to record.

    Raises:
        RuntimeError: No compute shaders (GL < 4.3) or a shader / buffer could not be created.
    """

    _BUFFERS = ("counts", "observed", "labels", "explored", "columns", "truth")

    def __init__(self, direct: DirectPass, intrinsics: CameraIntrinsics, spec: TraceSpec) -> None:
        if not np.array_equal(spec.grid.rotation, np.eye(3)):
            raise ValueError(
                "GLVoxelTrace: the grid must be world-aligned (the scene grid), got a rotated grid"
            )
        self.direct, self.intrinsics, self.spec = direct, intrinsics, spec
        self._programs: list[int] = []
        self._buffers: dict[str, int] = {}
        self._locations: dict[int, tuple[int, int]] = {}  # program -> (cam_rot, cam_pos) uniforms
        self.frames_traced = 0  # since the last reset; the version of the read-back caches
        self._cache: dict[str, tuple[int, np.ndarray]] = {}
        direct.make_current()
        try:
            self._build()
        except Exception:
            self.release()
            raise
        self.reset()

    # --- setup --------------------------------------------------------------------------------
    def _build(self) -> None:
        from OpenGL import GL
        from OpenGL.GL import shaders

        major = GL.glGetIntegerv(GL.GL_MAJOR_VERSION)
        minor = GL.glGetIntegerv(GL.GL_MINOR_VERSION)
        if (int(major), int(minor)) < (4, 3):
            raise RuntimeError(
                f"the GL voxel trace needs compute shaders (GL 4.3), the context has {major}.{minor}"
            )
        for free_pass in (0, 1):
            source = _COMPUTE_SHADER % {"group": _GROUP, "num_classes": NUM_CLASSES, "free_pass": free_pass}
            self._programs.append(shaders.compileProgram(shaders.compileShader(source, GL.GL_COMPUTE_SHADER)))
        s = self.spec
        nx, ny, nz = s.grid.shape
        truth = np.zeros(4, dtype=np.uint8)
        if s.ground_truth is not None:  # uint8 classes packed 4 per uint (little-endian bytes)
            flat = np.ascontiguousarray(s.ground_truth, dtype=np.uint8).reshape(-1)
            truth = np.zeros(-(-flat.size // 4) * 4, dtype=np.uint8)
            truth[: flat.size] = flat
        self._explored_init = np.where(s.floor_mask, 0, _NON_FLOOR).astype(np.uint32).reshape(-1)
        sizes = {
            "counts": 8,
            "observed": 4 * nx * ny * nz,
            "labels": 4 * nx * ny * nz,
            "explored": 4 * s.floor_mask.size,
            "columns": 4 * nx * ny,
            "truth": truth.nbytes,
        }
        for name in self._BUFFERS:
            buf = int(GL.glGenBuffers(1))
            self._buffers[name] = buf
            GL.glBindBuffer(GL.GL_SHADER_STORAGE_BUFFER, buf)
            data = truth if name == "truth" else None
            GL.glBufferData(GL.GL_SHADER_STORAGE_BUFFER, sizes[name], data, GL.GL_DYNAMIC_COPY)
        for program in self._programs:
            self._set_constant_uniforms(program)

    def _set_constant_uniforms(self, program: int) -> None:
        from OpenGL import GL

        s, intr = self.spec, self.intrinsics
        rc, g = s.raycast, s.grid
        GL.glUseProgram(program)

        def loc(name: str) -> int:
            return GL.glGetUniformLocation(program, name)

        GL.glUniform4f(loc("intr"), intr.fx, intr.fy, intr.cx, intr.cy)
        GL.glUniform2i(loc("image_size"), intr.width, intr.height)
        GL.glUniform3f(loc("grid_origin"), *(float(x) for x in g.origin))
        GL.glUniform1f(loc("voxel"), g.voxel_size)
        GL.glUniform3i(loc("grid_dims"), *g.shape)
        GL.glUniform1f(loc("hit_snap"), rc.hit_snap_m)
        GL.glUniform1i(loc("stride"), rc.pixel_stride)
        GL.glUniform1f(loc("free_step"), rc.free_step_m or g.voxel_size)
        GL.glUniform1f(
            loc("free_margin"), rc.free_margin_m if rc.free_margin_m is not None else 0.5 * g.voxel_size
        )
        GL.glUniform2f(loc("floor_origin"), *(float(x) for x in s.floor_origin))
        GL.glUniform1f(loc("floor_cell"), s.floor_cell)
        GL.glUniform2i(loc("floor_dims"), *s.floor_mask.shape)
        GL.glUniform2f(loc("floor_band"), *s.floor_band)
        k_lo, k_hi, _ = s.column_band.indices(g.shape[2])
        GL.glUniform2i(loc("band"), k_lo, k_hi)
        GL.glUniform1i(loc("label_source"), _LABEL_SOURCE_CODE[s.label_source])
        ranks = np.array([priority_rank(c) for c in range(NUM_CLASSES)], dtype=np.uint32)
        GL.glUniform1uiv(loc("rank_of"), NUM_CLASSES, ranks)
        self._locations[program] = (loc("cam_rot"), loc("cam_pos"))

    # --- per episode / frame ------------------------------------------------------------------
    @property
    def draw_trace(self) -> GLVoxelTrace:
        """This trace: frames drawn with ``SceneRenderer.render(trace=...)`` are traced right after the draw."""
        return self

    @property
    def needs_label_images(self) -> bool:
        """False: the label image is read on the GL side, from the attachment just drawn."""
        return False

    def record_captured(self, frames: Sequence[Frame]) -> None:
        """Nothing to do: the env drew the frames with :attr:`draw_trace`, which traced them already."""

    def trace_frame(self, frame: Frame) -> None:
        """Upload and trace a frame drawn elsewhere (it must have the pass's camera)."""
        if frame.intrinsics != self.intrinsics:
            raise ValueError("GLVoxelTrace.trace_frame: the frame's camera is not the pass's")
        self.trace_images(frame.depth, frame.labels, frame.cam_to_world)

    def reset(self) -> None:
        """Forget everything observed (a new episode)."""
        from OpenGL import GL

        self.direct.make_current()
        for name in ("counts", "observed", "labels", "columns"):
            GL.glBindBuffer(GL.GL_SHADER_STORAGE_BUFFER, self._buffers[name])
            GL.glClearBufferData(
                GL.GL_SHADER_STORAGE_BUFFER, GL.GL_R32UI, GL.GL_RED_INTEGER, GL.GL_UNSIGNED_INT, None
            )
        GL.glBindBuffer(GL.GL_SHADER_STORAGE_BUFFER, self._buffers["explored"])
        GL.glBufferSubData(GL.GL_SHADER_STORAGE_BUFFER, 0, self._explored_init.nbytes, self._explored_init)
        self.frames_traced = 0
        self._cache.clear()

    def trace_drawn(self, cam_to_world: np.ndarray) -> None:  # [4, 4] OpenCV camera to world
        """Trace the frame the direct pass drew last (its depth and colour attachments)."""
        from OpenGL import GL

        self.direct.make_current()
        self.frames_traced += 1
        pose = np.asarray(cam_to_world, dtype=np.float64)
        rot = pose[:3, :3].astype(np.float32)
        self._bind()
        w, h, stride = self.intrinsics.width, self.intrinsics.height, self.spec.raycast.pixel_stride
        rays = ((w + _GROUP - 1) // _GROUP, (h + _GROUP - 1) // _GROUP)
        free = ((-(-w // stride) + _GROUP - 1) // _GROUP, (-(-h // stride) + _GROUP - 1) // _GROUP)
        for program, groups in zip(self._programs, (rays, free), strict=True):
            GL.glUseProgram(program)
            loc_rot, loc_pos = self._locations[program]
            GL.glUniformMatrix3fv(loc_rot, 1, GL.GL_TRUE, rot)
            GL.glUniform3f(loc_pos, *(float(x) for x in pose[:3, 3]))
            GL.glDispatchCompute(groups[0], groups[1], 1)
        GL.glMemoryBarrier(GL.GL_SHADER_STORAGE_BARRIER_BIT | GL.GL_BUFFER_UPDATE_BARRIER_BIT)

    def _bind(self) -> None:
        """Bind the attachments (units 1, 2: the draw uses unit 0 only) and the buffers, once per pass.

        The pass's context is used by the pass and its traces only, so the bindings stay until
        another trace of the same pass binds its own.
        """
        from OpenGL import GL

        if getattr(self.direct, "bound_trace", None) is self:
            return
        GL.glActiveTexture(GL.GL_TEXTURE1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.direct.depth_texture)
        GL.glActiveTexture(GL.GL_TEXTURE2)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.direct.color_texture)
        GL.glActiveTexture(GL.GL_TEXTURE0)
        for binding, name in enumerate(self._BUFFERS):
            GL.glBindBufferBase(GL.GL_SHADER_STORAGE_BUFFER, binding, self._buffers[name])
        self.direct.bound_trace = self

    def trace_images(
        self,
        depth: np.ndarray,  # [H, W] float32 z-depth, metres, 0 = no hit
        labels: np.ndarray | None,  # [H, W] uint8 class ids (label_source="image")
        cam_to_world: np.ndarray,  # [4, 4] OpenCV camera to world
    ) -> None:
        """Trace a frame given as arrays (uploaded into the pass's attachments first)."""
        from OpenGL import GL

        h, w = self.intrinsics.height, self.intrinsics.width
        depth = np.ascontiguousarray(depth, dtype=np.float32)
        if depth.shape != (h, w):
            raise ValueError(
                f"GLVoxelTrace.trace_images: depth has shape {depth.shape}, the camera is {(h, w)}"
            )
        if self.spec.label_source == "image" and labels is None:
            raise ValueError(
                "GLVoxelTrace.trace_images: label_source='image' needs the label image (got None)"
            )
        self.direct.make_current()
        GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.direct.depth_texture)
        GL.glTexSubImage2D(GL.GL_TEXTURE_2D, 0, 0, 0, w, h, GL.GL_RED, GL.GL_FLOAT, depth)
        if labels is not None:
            rgba = np.zeros((h, w, 4), dtype=np.uint8)
            rgba[:, :, 3] = labels
            GL.glBindTexture(GL.GL_TEXTURE_2D, self.direct.color_texture)
            GL.glTexSubImage2D(GL.GL_TEXTURE_2D, 0, 0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, rgba)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)  # unit 0: the draw's own binding point
        self.trace_drawn(cam_to_world)

    # --- read-back ----------------------------------------------------------------------------
    def counts(self) -> tuple[int, int]:
        """``(observed voxels, explored floor cells)`` since the last reset."""
        out = self._read("counts", (2,))
        return int(out[0]), int(out[1])

    def observed(self) -> np.ndarray:
        """``[X, Y, Z]`` bool, read-only: voxels observed since the last reset."""
        return self._cached("observed", lambda: self._read("observed", self.spec.grid.shape) != 0)

    def labels(self) -> np.ndarray:
        """``[X, Y, Z]`` uint8, read-only: class of each voxel (0 = never hit by a classed surface)."""
        return self._cached(
            "labels", lambda: (self._read("labels", self.spec.grid.shape) & 0xFF).astype(np.uint8)
        )

    def columns(self) -> tuple[np.ndarray, np.ndarray]:
        """``(occupied [X, Y] bool, observed [X, Y] bool)``: a class in ``column_band`` / anything observed."""
        bits = self._cached("columns", lambda: self._read("columns", self.spec.grid.shape[:2]))
        return (bits & 2) != 0, (bits & 1) != 0

    def explored(self) -> np.ndarray:
        """``[NX, NY]`` bool, read-only: explored floor cells."""
        return self._cached("explored", lambda: self._read("explored", self.spec.floor_mask.shape) == 1)

    def _cached(self, key: str, read) -> np.ndarray:  # read: () -> np.ndarray
        hit = self._cache.get(key)
        if hit is not None and hit[0] == self.frames_traced:
            return hit[1]
        value = read()
        value.flags.writeable = False
        self._cache[key] = (self.frames_traced, value)
        return value

    def _read(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """The storage buffer ``name`` as a C-order uint32 array of ``shape``."""
        from OpenGL import GL

        self.direct.make_current()
        out = np.empty(shape, dtype=np.uint32)
        GL.glBindBuffer(GL.GL_SHADER_STORAGE_BUFFER, self._buffers[name])
        GL.glGetBufferSubData(GL.GL_SHADER_STORAGE_BUFFER, 0, out.nbytes, out.ctypes.data_as(ctypes.c_void_p))
        return out

    # --- teardown -----------------------------------------------------------------------------
    def release(self) -> None:
        """Free the GL objects (the context stays the pass's); safe to call twice."""
        if self.direct.offscreen is not None:  # else the context is gone, and everything with it
            from OpenGL import GL

            self.direct.make_current()
            if self._buffers:
                GL.glDeleteBuffers(len(self._buffers), list(self._buffers.values()))
            for program in self._programs:
                GL.glDeleteProgram(program)
        if getattr(self.direct, "bound_trace", None) is self:
            self.direct.bound_trace = None
        self._buffers, self._programs = {}, []
