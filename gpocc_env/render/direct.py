"""The "direct" draw path: one shader, one pass, raw OpenGL; RGB, z-depth and labels together.

pyrender spends ~12 ms of Python per pass on a 128 x 128 frame (uniform uploads, per-primitive
binding, framebuffer bookkeeping) while rasterising the ~4k triangles of a room takes 1-2 ms on
llvmpipe. This path keeps pyrender only for the EGL/OSMesa context (:mod:`gl_context`) and draws
the merged colour batches itself:

- one program: the vertex shader transforms by a single view-projection uniform; the fragment
  shader writes the baked colour (times the texture when the batch has one) to attachment 0 and
  the class id, ``flat``-interpolated, to an ``R8`` attachment 1 (``id / 255`` converts back to the
  id exactly: unsigned-normalised conversion rounds ``f * 255``);
- one VAO per batch, uploaded once; an FBO without multisampling (labels must be exact);
- per frame: one uniform, one draw per batch, ``glReadPixels`` of what was asked for.

The projection is pyrender's ``IntrinsicsCamera.get_projection_matrix`` and the depth linearisation
is pyrender's ``_read_main_framebuffer`` formula (0 where nothing is hit), so both paths give the
same depth at pixel centres.
"""

from __future__ import annotations

import ctypes
import logging
from typing import Any

import numpy as np

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.render.config import RenderConfig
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
flat out float v_class;
void main() {
    gl_Position = view_proj * vec4(position, 1.0);
    v_color = color;
    v_uv = uv;
    v_class = class_id;
}
"""

_FRAGMENT_SHADER = """#version 330 core
in vec4 v_color;
in vec2 v_uv;
flat in float v_class;
uniform bool textured;
uniform sampler2D base_texture;
layout(location = 0) out vec4 frag_color;
layout(location = 1) out vec4 frag_label;
void main() {
    vec4 c = v_color;
    if (textured) {
        c = c * texture(base_texture, v_uv);
    }
    frag_color = clamp(c, 0.0, 1.0);
    frag_label = vec4(v_class / 255.0, 0.0, 0.0, 1.0);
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


def linearize_depth(
    buffer: np.ndarray,  # [H, W] float32 window depth in [0, 1], rows bottom-up or top-down
    znear: float,
    zfar: float,
) -> np.ndarray:
    """z-depth in metres from the depth buffer, pyrender's formula; 0 where the buffer is 1 (no hit)."""
    ndc = 2.0 * buffer - 1.0
    z = (2.0 * znear * zfar) / (zfar + znear - ndc * (zfar - znear))
    return np.where(buffer == 1.0, np.float32(0.0), z).astype(np.float32)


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
        self._proj = projection_matrix(intrinsics, config.znear, config.zfar)
        self.offscreen: Any = create_offscreen(
            self._width, self._height, config.platform, config.llvmpipe_threads
        )
        self._buffers: list[int] = []
        self._vaos: list[tuple[int, int, int | None]] = []  # (vao, vertex count, texture or None)
        self._textures: list[int] = []
        self._renderbuffers: list[int] = []
        self._program = 0
        self._fbo = 0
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
            colors = baked_colors(batch.colors, batch.normals, self._config.ambient)
            vao = GL.glGenVertexArrays(1)
            GL.glBindVertexArray(vao)
            self._attribute(0, np.ascontiguousarray(batch.positions, dtype=np.float32), 3, GL.GL_FLOAT)
            self._attribute(1, np.ascontiguousarray(colors, dtype=np.uint8), 4, GL.GL_UNSIGNED_BYTE, True)
            self._attribute(2, np.ascontiguousarray(batch.class_ids, dtype=np.float32), 1, GL.GL_FLOAT)
            texture = None
            if batch.texture is not None and batch.texcoords is not None:
                self._attribute(3, np.ascontiguousarray(batch.texcoords, dtype=np.float32), 2, GL.GL_FLOAT)
                texture = self._texture(batch.texture)
            else:
                GL.glVertexAttrib2f(3, 0.0, 0.0)
            self._vaos.append((vao, len(batch.positions), texture))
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
        attachments = [
            (GL.GL_RGBA8, GL.GL_COLOR_ATTACHMENT0),
            (GL.GL_R8, GL.GL_COLOR_ATTACHMENT1),
            (GL.GL_DEPTH_COMPONENT24, GL.GL_DEPTH_ATTACHMENT),
        ]
        for internal, attachment in attachments:
            rb = GL.glGenRenderbuffers(1)
            self._renderbuffers.append(rb)
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, internal, self._width, self._height)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, attachment, GL.GL_RENDERBUFFER, rb)
        GL.glDrawBuffers(2, [GL.GL_COLOR_ATTACHMENT0, GL.GL_COLOR_ATTACHMENT1])
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"direct render path: framebuffer incomplete (status 0x{int(status):x})")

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

        self.offscreen._platform.make_current()  # several renderers may share the thread
        view_proj = (self._proj @ np.linalg.inv(gl_pose)).astype(np.float32)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._fbo)
        GL.glViewport(0, 0, self._width, self._height)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glUseProgram(self._program)
        GL.glUniformMatrix4fv(self._loc_view_proj, 1, GL.GL_TRUE, view_proj)
        for vao, count, texture in self._vaos:
            GL.glUniform1i(self._loc_textured, int(texture is not None))
            if texture is not None:
                GL.glActiveTexture(GL.GL_TEXTURE0)
                GL.glBindTexture(GL.GL_TEXTURE_2D, texture)
            GL.glBindVertexArray(vao)
            GL.glDrawArrays(GL.GL_TRIANGLES, 0, count)
        GL.glBindVertexArray(0)
        w, h = self._width, self._height
        rgb = depth = labels = None
        if want_rgb:
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
            rgb = np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()
        if want_labels:
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT1)
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_RED, GL.GL_UNSIGNED_BYTE)
            labels = np.frombuffer(buf, dtype=np.uint8).reshape(h, w)[::-1].copy()
        if want_depth:
            buf = GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
            raw = np.frombuffer(buf, dtype=np.float32).reshape(h, w)[::-1]
            depth = linearize_depth(raw, self._config.znear, self._config.zfar)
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
            release_offscreen(offscreen)

    def abandon(self) -> None:
        """Drop a pass inherited through ``fork`` without calling into the parent's GL state."""
        offscreen, self.offscreen = self.offscreen, None
        if offscreen is not None:
            abandon_offscreen(offscreen)
