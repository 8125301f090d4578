"""Configuration of the offscreen renderer (camera model, clipping planes, lighting, GL platform)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.config import StrictConfig

RenderPlatform = Literal["egl", "osmesa"]
LightingMode = Literal["baked", "headlight"]
RenderBackend = Literal["direct", "pyrender"]
_BACKENDS: tuple[str, ...] = ("direct", "pyrender")
_PLATFORMS: tuple[str, ...] = ("egl", "osmesa")
_LIGHTING: tuple[str, ...] = ("baked", "headlight")


@dataclass(frozen=True)
class RenderConfig(StrictConfig):
    """How :class:`~gpocc_env.render.renderer.SceneRenderer` draws a frame.

    Attributes:
        width: Image width, pixels (ignored when ``intrinsics`` is given).
        height: Image height, pixels (ignored when ``intrinsics`` is given).
        hfov_deg: Horizontal field of view, degrees (Habitat's default 90; ignored with ``intrinsics``).
        znear: Near clipping plane, metres; nothing closer is drawn (its depth reads 0).
        zfar: Far clipping plane, metres; nothing farther is drawn (its depth reads 0).
        platform: Headless OpenGL platform. ``PYOPENGL_PLATFORM`` is set from it when unset; when the
            variable is already set (the user chose, e.g. ``osmesa``) the variable wins, because
            PyOpenGL binds to it at its first import.
        ambient: Ambient light intensity (grey), 0..1.
        light_intensity: Intensity of the directional headlight that moves with the camera
            (``lighting="headlight"`` only).
        lighting: ``"baked"`` (default): Lambertian shading by a fixed key light plus ``ambient``,
            baked into the vertex colours once and drawn with pyrender's unlit ``FLAT`` shader.
            ``"headlight"``: pyrender's PBR shader with a headlight that moves with the camera;
            about 5x slower on a software GL (llvmpipe), where its fragment shader dominates.
        intrinsics: Full pinhole intrinsics; overrides ``hfov_deg``, ``width`` and ``height``.
        llvmpipe_threads: Rasterizer threads of Mesa's software GL (``LP_NUM_THREADS``, set from
            this when unset, before the first context of the process). 0 rasterizes in the calling
            thread: a process forked after llvmpipe started threads deadlocks in its first GL call
            (the threads do not survive the fork), and env workers in several processes would
            oversubscribe the cores anyway. Ignored by hardware drivers.
        backend: ``"direct"`` (default): one raw-OpenGL pass draws RGB, depth and labels together
            (:mod:`gpocc_env.render.direct`; no multisampling), ~4x faster than pyrender's per-frame
            Python. Falls back to ``"pyrender"`` with a warning when it cannot be created, and is
            not used with ``lighting="headlight"`` (pyrender's PBR shader). ``"pyrender"``: one
            pyrender pass for colour (4x multisampled) and one ``SEG`` pass for labels.
        key_light_dir: Direction towards the baked key light (world, z up; normalised here), or None
            for the fixed default (``gl_scene.KEY_LIGHT_DIR``). Domain randomisation of the data
            sets varies it; ``lighting="baked"`` only.
        key_light_strength: Scale of the baked key light's diffuse term (1 = the default shading;
            the shade is clipped to 1). ``lighting="baked"`` only.
        cull_tile_m: The direct pass cuts each batch into square cells of this size (metres, floor
            plan) and draws only the cells whose box meets the view frustum (:mod:`.culling`; the
            image is unchanged). None: draw everything.
    """

    width: int = 128
    height: int = 128
    hfov_deg: float = 90.0
    znear: float = 0.05
    zfar: float = 20.0
    platform: RenderPlatform = "egl"
    ambient: float = 0.35
    light_intensity: float = 3.0
    lighting: LightingMode = "baked"
    intrinsics: CameraIntrinsics | None = None
    llvmpipe_threads: int = 0
    backend: RenderBackend = "direct"
    cull_tile_m: float | None = 2.0
    key_light_dir: tuple[float, float, float] | None = None
    key_light_strength: float = 1.0

    def __post_init__(self) -> None:
        if self.cull_tile_m is not None and not self.cull_tile_m > 0:
            raise ValueError(f"RenderConfig.cull_tile_m must be positive or None, got {self.cull_tile_m}")
        if self.intrinsics is None:
            if int(self.width) <= 0 or int(self.height) <= 0:
                raise ValueError(
                    f"RenderConfig: width and height must be positive, got {self.width}x{self.height}"
                )
            if not 0.0 < self.hfov_deg < 180.0:
                raise ValueError(f"RenderConfig.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        elif not isinstance(self.intrinsics, CameraIntrinsics):
            raise TypeError(
                f"RenderConfig.intrinsics must be a CameraIntrinsics or None, got {type(self.intrinsics).__name__}"
            )
        if not 0.0 < self.znear < self.zfar:
            raise ValueError(f"RenderConfig: need 0 < znear < zfar, got znear={self.znear}, zfar={self.zfar}")
        if self.platform not in _PLATFORMS:
            raise ValueError(f"RenderConfig.platform must be one of {_PLATFORMS}, got {self.platform!r}")
        if int(self.llvmpipe_threads) < 0:
            raise ValueError(f"RenderConfig.llvmpipe_threads must be >= 0, got {self.llvmpipe_threads}")
        if self.backend not in _BACKENDS:
            raise ValueError(f"RenderConfig.backend must be one of {_BACKENDS}, got {self.backend!r}")
        if self.lighting not in _LIGHTING:
            raise ValueError(f"RenderConfig.lighting must be one of {_LIGHTING}, got {self.lighting!r}")
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"RenderConfig.ambient must be in [0, 1], got {self.ambient}")
        if self.key_light_dir is not None:
            d = tuple(float(v) for v in self.key_light_dir)
            if len(d) != 3 or not math.isfinite(sum(d)) or math.hypot(*d) < 1e-9:
                raise ValueError(
                    f"RenderConfig.key_light_dir must be a non-zero 3-vector or None, got {self.key_light_dir}"
                )
            norm = math.hypot(*d)
            object.__setattr__(self, "key_light_dir", tuple(v / norm for v in d))
        if not (math.isfinite(self.key_light_strength) and self.key_light_strength >= 0.0):
            raise ValueError(f"RenderConfig.key_light_strength must be >= 0, got {self.key_light_strength}")
        if self.light_intensity < 0.0:
            raise ValueError(f"RenderConfig.light_intensity must be >= 0, got {self.light_intensity}")

    def camera_intrinsics(self) -> CameraIntrinsics:
        """The camera model: ``intrinsics`` when given, else square pixels from ``hfov_deg`` and the size."""
        if self.intrinsics is not None:
            return self.intrinsics
        return CameraIntrinsics.from_hfov(self.hfov_deg, int(self.width), int(self.height))
