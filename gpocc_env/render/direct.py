"""The "direct" draw path: one shader, one pass, raw OpenGL; RGB, z-depth and labels together.

pyrender spends ~12 ms of Python per pass on a 128 x 128 frame (uniform uploads, per-primitive
binding, framebuffer bookkeeping) while rasterising the ~4k triangles of a room takes 1-2 ms on
llvmpipe. This path keeps pyrender only for the EGL/OSMesa context (:mod:`gl_context`) and draws
the merged colour batches itself:

- one program: the vertex shader transforms by a single view-projection uniform; the fragment
  shader writes the baked colour (times the texture when the batch has one) to the RGB of the
  ``RGBA8`` attachment 0 and the class id, ``flat``-interpolated, to its alpha (``id / 255``
  converts back to the id exactly: unsigned-normalised conversion rounds ``f * 255``), and the
  z-depth in metres to the ``R32F`` attachment 1 (the clip-space ``w``, which is the camera-frame
  depth; perspective-correct interpolation makes it exact at pixel centres; cleared to 0 = no hit);
- one VAO per batch, uploaded once, its triangles sorted into floor-plan cells (:mod:`.culling`);
  an FBO without multisampling (labels must be exact);
- per frame: one uniform, one ``glMultiDrawArrays`` per batch over the cells in view, one
  ``glReadPixels`` per attachment asked for.
  The projection flips y, so GL's first framebuffer row is the image's top row: the read-back is
  already in image order and the attachments are in the layout :mod:`gpocc_env.voxels.trace.gl` indexes;
- moving geometry (:meth:`DirectPass.set_dynamic`, the driving env's traffic): one more VAO,
  re-uploaded when it changes and drawn unculled after the static batches.

The projection is pyrender's ``IntrinsicsCamera.get_projection_matrix`` (then y-flipped), so both
paths sample the same pixel centres; attachments 0 and 1 are textures, which the voxel trace reads
in place (no read-back) right after the draw.
"""

from __future__ import annotations

import ctypes
import logging
from typing import Any

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.render.config import RenderConfig
from gpocc_env.render.culling import (
    ChunkedSoup,
    boxes_in_frustum,
    chunk_triangle_soup,
    frustum_planes,
    visible_ranges,
)
from gpocc_env.render.gl_context import abandon_offscreen, create_offscreen, release_offscreen
from gpocc_env.render.gl_scene import baked_colors
from gpocc_env.render.merge import MergedScene

logger = logging.getLogger(__name__)

_VERTEX_SHADER = """#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec4 color;
layout(location = 2) in float class_id;
layout(location = 3) in vec2 uv;
uniform mat4 view_proj;
out vec4 v_color;
out vec2 v_uv;
out float v_depth;
flat out float v_class;
void main() {
    gl_Position = view_proj * vec4(position, 1.0);
    v_color = color;
    v_uv = uv;
    v_depth = gl_Position.w;  // = -z of the OpenGL camera frame = OpenCV z-depth, metres
    v_class = class_id;
}
"""

_FRAGMENT_SHADER = """#version 330 core
in vec4 v_color;
in vec2 v_uv;
in float v_depth;
flat in float v_class;
uniform bool textured;
uniform sampler2D base_texture;
layout(location = 0) out vec4 frag_color;
layout(location = 1) out float frag_depth;
void main() {
    vec4 c = v_color;
    if (textured) {
        c = c * texture(base_texture, v_uv);
    }
    frag_color = vec4(clamp(c.rgb, 0.0, 1.0), v_class / 255.0);
    frag_depth = v_depth;
}
"""


def projection_matrix(intr: CameraIntrinsics, znear: float, zfar: float) -> np.ndarray:
    """``[4, 4]`` OpenGL projection of pyrender's ``IntrinsicsCamera`` (cy measured from the image top)."""
    w, h = float(intr.width), float(intr.height)
    p = np.zeros((4, 4))
    p[0, 0] = 2.0 * intr.fx / w
    p[1, 1] = 2.0 * intr.fy / h
    p[0, 2] = 1.0 - 2.0 * intr.cx / w
    p[1, 2] = 2.0 * intr.cy / h - 1.0
    p[3, 2] = -1.0
    p[2, 2] = (zfar + znear) / (znear - zfar)
    p[2, 3] = (2.0 * zfar * znear) / (znear - zfar)
    return p


# Image rows top-down in the framebuffer (see the module docstring).
_FLIP_Y = np.diag([1.0, -1.0, 1.0, 1.0])


class DirectPass:
    """A GL context with the merged scene uploaded, drawing RGB + labels + depth in one pass.

    Args:
        merged: The merged batches (colour batches must carry ``class_ids``).
        config: Camera, clipping planes and ambient term (``lighting`` must be ``"baked"``).
        intrinsics: The camera model (``config.camera_intrinsics()``).

    Raises:
        RuntimeError: The context, the shaders or the framebuffer could not be created.
    """

    def __init__(self, merged: MergedScene, config: RenderConfig, intrinsics: CameraIntrinsics):
        if config.lighting != "baked":
            raise RuntimeError(f"the direct path draws baked lighting only, not {config.lighting!r}")
        self._config = config
        self._width, self._height = int(intrinsics.width), int(intrinsics.height)
        self._proj = _FLIP_Y @ projection_matrix(intrinsics, config.znear, config.zfar)
        self.offscreen: Any = create_offscreen(
            self._width, self._height, config.platform, config.llvmpipe_threads
        )
        self._buffers: list[int] = []
        self._vaos: list[tuple[int, ChunkedSoup, int | None]] = []  # (vao, its cells, texture or None)
        self._textures: list[int] = []
        self._renderbuffers: list[int] = []
        self.color_texture = 0  # RGBA8: rgb + class id in alpha, rows top-down
        self.depth_texture = 0  # R32F: z-depth, metres, 0 = no hit, rows top-down
        self.bound_trace: object | None = (
            None  # the voxel trace whose bindings are current (gpocc_env.voxels.trace.gl)
        )
        self._program = 0
        self._fbo = 0
        # set_dynamic's VAO, its 3 buffers and its corner count (moving actors), or None.
        self._dynamic: tuple[int, list[int], int] | None = None
        try:
            self.offscreen._platform.make_current()
            self._build(merged)
        except Exception:
            self.release()
            raise

    # --- setup --------------------------------------------------------------------------------
    def _build(self, merged: MergedScene) -> None:
        from OpenGL import GL
        from OpenGL.GL import shaders

        self._program = shaders.compileProgram(
            shaders.compileShader(_VERTEX_SHADER, GL.GL_VERTEX_SHADER),
            shaders.compileShader(_FRAGMENT_SHADER, GL.GL_FRAGMENT_SHADER),
            validate=False,  # validation needs a bound VAO; the draw calls check everything anyway
        )
        self._loc_view_proj = GL.glGetUniformLocation(self._program, "view_proj")
        self._loc_textured = GL.glGetUniformLocation(self._program, "textured")
        GL.glUseProgram(self._program)
        GL.glUniform1i(GL.glGetUniformLocation(self._program, "base_texture"), 0)
        for batch in merged.color_batches:
            if batch.class_ids is None:
                raise RuntimeError("colour batch without class_ids (merge_scene of an older version?)")
            colors = baked_colors(
                batch.colors,
                batch.normals,
                self._config.ambient,
                self._config.key_light_dir,
                self._config.key_light_strength,
            )
            tile = self._config.cull_tile_m
            soup = chunk_triangle_soup(batch.positions, tile if tile is not None else np.inf)
            o = soup.order
            vao = GL.glGenVertexArrays(1)
            GL.glBindVertexArray(vao)
            self._attribute(0, np.ascontiguousarray(batch.positions[o], dtype=np.float32), 3, GL.GL_FLOAT)
            self._attribute(1, np.ascontiguousarray(colors[o], dtype=np.uint8), 4, GL.GL_UNSIGNED_BYTE, True)
            self._attribute(2, np.ascontiguousarray(batch.class_ids[o], dtype=np.float32), 1, GL.GL_FLOAT)
            texture = None
            if batch.texture is not None and batch.texcoords is not None:
                self._attribute(3, np.ascontiguousarray(batch.texcoords[o], dtype=np.float32), 2, GL.GL_FLOAT)
                texture = self._texture(batch.texture)
            else:
                GL.glVertexAttrib2f(3, 0.0, 0.0)
            self._vaos.append((vao, soup, texture))
        self._chunk_lo = np.concatenate([s.lo for _, s, _ in self._vaos] or [np.zeros((0, 3))])
        self._chunk_hi = np.concatenate([s.hi for _, s, _ in self._vaos] or [np.zeros((0, 3))])
        self._chunk_split = np.cumsum([len(s.first) for _, s, _ in self._vaos])[:-1]
        GL.glBindVertexArray(0)
        self._framebuffer()
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glDisable(GL.GL_CULL_FACE)  # shells are seen from both sides (pyrender: doubleSided)
        GL.glDisable(GL.GL_BLEND)
        GL.glDisable(GL.GL_MULTISAMPLE)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        GL.glClearColor(0.0, 0.0, 0.0, 0.0)
        GL.glClearDepth(1.0)

    def _attribute(self, loc: int, data: np.ndarray, size: int, kind: int, normalized: bool = False) -> None:
        from OpenGL import GL

        vbo = GL.glGenBuffers(1)
        self._buffers.append(vbo)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_STATIC_DRAW)
        GL.glEnableVertexAttribArray(loc)
        GL.glVertexAttribPointer(loc, size, kind, normalized, 0, ctypes.c_void_p(0))

    def _texture(self, image: np.ndarray) -> int:  # [h, w, 3|4] uint8, rows top-down
        from OpenGL import GL

        fmt = GL.GL_RGBA if image.shape[-1] == 4 else GL.GL_RGB
        tex = GL.glGenTextures(1)
        self._textures.append(tex)
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
        # Rows flipped as pyrender's Texture does: OpenGL's first row is v = 0 (the image bottom).
        data = np.ascontiguousarray(np.flip(image, axis=0))
        h, w = image.shape[:2]
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, fmt, w, h, 0, fmt, GL.GL_UNSIGNED_BYTE, data)
        GL.glGenerateMipmap(GL.GL_TEXTURE_2D)
        # pyrender's defaults: trilinear minification, linear magnification, repeat.
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_S, GL.GL_REPEAT)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_T, GL.GL_REPEAT)
        return tex

    def _framebuffer(self) -> None:
        from OpenGL import GL

        self._fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
        for internal, attachment in (
            (GL.GL_RGBA8, GL.GL_COLOR_ATTACHMENT0),
            (GL.GL_R32F, GL.GL_COLOR_ATTACHMENT1),
        ):
            tex = GL.glGenTextures(1)
            self._textures.append(tex)
            GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
            GL.glTexStorage2D(GL.GL_TEXTURE_2D, 1, internal, self._width, self._height)
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_NEAREST)
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_NEAREST)
            GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, attachment, GL.GL_TEXTURE_2D, tex, 0)
            if attachment == GL.GL_COLOR_ATTACHMENT0:
                self.color_texture = tex
            else:
                self.depth_texture = tex
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
        rb = GL.glGenRenderbuffers(1)
        self._renderbuffers.append(rb)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, self._width, self._height)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, rb)
        GL.glDrawBuffers(2, [GL.GL_COLOR_ATTACHMENT0, GL.GL_COLOR_ATTACHMENT1])
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"direct render path: framebuffer incomplete (status 0x{int(status):x})")

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` of the attachments, pixels."""
        return self._width, self._height

    def make_current(self) -> None:
        """Make this pass's context current (several renderers may share the thread)."""
        self.offscreen._platform.make_current()

    def set_dynamic(
        self,
        positions: np.ndarray,  # [3T, 3] float32 world, three corners per triangle
        colors: np.ndarray,  # [3T, 4] uint8 baked RGBA
        class_ids: np.ndarray,  # [3T] class id of every corner
    ) -> None:
        """Replace the dynamic triangles drawn after the static batches (moving actors), unculled.

        One small buffer upload per call; the env calls it once per step, then draws every camera.
        """
        from OpenGL import GL

        self.make_current()
        if self._dynamic is None:
            vao = GL.glGenVertexArrays(1)
            buffers = list(GL.glGenBuffers(3))
            self._dynamic = (vao, buffers, 0)
            self._buffers.extend(buffers)
        vao, buffers, _ = self._dynamic
        GL.glBindVertexArray(vao)
        for loc, (data, size, kind, norm) in enumerate(
            (
                (np.ascontiguousarray(positions, dtype=np.float32), 3, GL.GL_FLOAT, False),
                (np.ascontiguousarray(colors, dtype=np.uint8), 4, GL.GL_UNSIGNED_BYTE, True),
                (np.ascontiguousarray(class_ids, dtype=np.float32), 1, GL.GL_FLOAT, False),
            )
        ):
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, buffers[loc])
            GL.glBufferData(
                GL.GL_ARRAY_BUFFER, max(data.nbytes, 4), data if data.nbytes else None, GL.GL_DYNAMIC_DRAW
            )
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, size, kind, norm, 0, ctypes.c_void_p(0))
        GL.glVertexAttrib2f(3, 0.0, 0.0)
        GL.glBindVertexArray(0)
        self._dynamic = (vao, buffers, len(positions))

    # --- per frame ----------------------------------------------------------------------------
    def draw(
        self,
        gl_pose: np.ndarray,  # [4, 4] OpenGL camera to world
        want_rgb: bool,
        want_depth: bool,
        want_labels: bool,
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Draw one frame; return ``(rgb [H, W, 3] uint8, depth [H, W] float32, labels [H, W] uint8)``.

        Images not asked for are None. Rows are top-down (image convention).
        """
        from OpenGL import GL

        self.make_current()
        view_proj = (self._proj @ np.linalg.inv(gl_pose)).astype(np.float32)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
        GL.glViewport(0, 0, self._width, self._height)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)  # colour 0: label 0, depth 0
        GL.glUseProgram(self._program)
        GL.glUniformMatrix4fv(self._loc_view_proj, 1, GL.GL_TRUE, view_proj)
        planes = frustum_planes(view_proj)
        in_view = np.split(boxes_in_frustum(planes, self._chunk_lo, self._chunk_hi), self._chunk_split)
        for (vao, soup, texture), visible in zip(self._vaos, in_view, strict=True):
            first, count = visible_ranges(soup, visible)
            if len(first) == 0:
                continue
            GL.glUniform1i(self._loc_textured, int(texture is not None))
            if texture is not None:
                GL.glActiveTexture(GL.GL_TEXTURE0)
                GL.glBindTexture(GL.GL_TEXTURE_2D, texture)
            GL.glBindVertexArray(vao)
            if len(first) == 1:
                GL.glDrawArrays(GL.GL_TRIANGLES, int(first[0]), int(count[0]))
            else:
                GL.glMultiDrawArrays(GL.GL_TRIANGLES, first, count, len(first))
        if self._dynamic is not None and self._dynamic[2] > 0:
            GL.glUniform1i(self._loc_textured, 0)
            GL.glBindVertexArray(self._dynamic[0])
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, self._dynamic[2])
        GL.glBindVertexArray(0)
        w, h = self._width, self._height
        rgb = depth = labels = None
        if want_rgb or want_labels:
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
            rgba = np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 4)
            if want_rgb:
                rgb = np.ascontiguousarray(rgba[:, :, :3])
            if want_labels:
                labels = np.ascontiguousarray(rgba[:, :, 3])
        if want_depth:
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT1)
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_RED, GL.GL_FLOAT)
            depth = np.frombuffer(buf, dtype=np.float32).reshape(h, w).copy()
        return rgb, depth, labels

    # --- teardown -----------------------------------------------------------------------------
    def release(self) -> None:
        """Free our GL objects and destroy the context (this process's pass only)."""
        offscreen, self.offscreen = self.offscreen, None
        if offscreen is None:
            return
        try:
            from OpenGL import GL

            offscreen._platform.make_current()
            if self._vaos:
                GL.glDeleteVertexArrays(len(self._vaos), [v for v, _, _ in self._vaos])
            if self._dynamic is not None:
                GL.glDeleteVertexArrays(1, [self._dynamic[0]])
            if self._buffers:
                GL.glDeleteBuffers(len(self._buffers), self._buffers)
            if self._textures:
                GL.glDeleteTextures(self._textures)
            if self._renderbuffers:
                GL.glDeleteRenderbuffers(len(self._renderbuffers), self._renderbuffers)
            if self._fbo:
                GL.glDeleteFramebuffers(1, [self._fbo])
            if self._program:
                GL.glDeleteProgram(self._program)
        except Exception as err:  # best effort: destroying the context frees everything anyway
            logger.debug("freeing direct-path GL objects failed: %s", err)
        finally:
            self._vaos, self._buffers, self._textures, self._renderbuffers = [], [], [], []
            self._dynamic = None
            release_offscreen(offscreen)

    def abandon(self) -> None:
        """Drop a pass inherited through ``fork`` without calling into the parent's GL state."""
        offscreen, self.offscreen = self.offscreen, None
        if offscreen is not None:
            abandon_offscreen(offscreen)
