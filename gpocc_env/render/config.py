"""The camera config of the project: one pinhole camera as the renderer draws it, and the agent's rig.

- :class:`RenderConfig`: one camera (image size, field of view or full intrinsics, clipping planes)
  and how it is drawn (lighting, GL platform, backend, culling). The camera's fields are defined
  here and nowhere else.
- :class:`CameraConfig`: the rig of ``GPOcc/Explore-v0`` (``ExploreConfig.camera``), a
  :class:`RenderConfig` plus the number of cameras and their yaw offsets; the env hands it to the
  renderer as it is, so every field above can be set from ``gymnasium.make(camera={...})``. The data
  sets are rendered with the same class (``perception.data.config:DatasetConfig.camera``).

The far plane differs between the two on purpose: the env's rig clips at 10 m
(:data:`ENV_ZFAR_M`: its ``depth`` observation space is ``[0, zfar]``), while :class:`RenderConfig`
and the data sets keep 20 m (:data:`RENDER_ZFAR_M`), what the shipped checkpoints were trained and
evaluated on (the val data on disk was rendered with it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from gpocc_env.core.camera import CameraIntrinsics
from gpocc_env.core.config import StrictConfig, is_int
from gpocc_env.core.limits import MAX_IMAGE_SIDE

RenderPlatform = Literal["egl", "osmesa"]
LightingMode = Literal["baked", "headlight"]
RenderBackend = Literal["direct", "pyrender"]
_BACKENDS: tuple[str, ...] = ("direct", "pyrender")
_PLATFORMS: tuple[str, ...] = ("egl", "osmesa")
_LIGHTING: tuple[str, ...] = ("baked", "headlight")
RENDER_ZFAR_M = 20.0  # far plane of RenderConfig and of the data sets (the shipped checkpoints' data)
ENV_ZFAR_M = 10.0  # far plane of the env's rig (CameraConfig)


@dataclass(frozen=True)
class RenderConfig(StrictConfig):
    """How :class:`~gpocc_env.render.renderer.SceneRenderer` draws a frame.

    Attributes:
        width: Image width, pixels (an int, at most :data:`~gpocc_env.core.limits.MAX_IMAGE_SIDE`);
            taken from ``intrinsics`` when that is given.
        height: Image height, pixels (likewise).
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
    zfar: float = RENDER_ZFAR_M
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
        owner = type(self).__name__
        if self.cull_tile_m is not None and not self.cull_tile_m > 0:
            raise ValueError(f"{owner}.cull_tile_m must be positive or None, got {self.cull_tile_m}")
        if self.intrinsics is not None:
            if not isinstance(self.intrinsics, CameraIntrinsics):
                raise TypeError(
                    f"{owner}.intrinsics must be a CameraIntrinsics or None, got {type(self.intrinsics).__name__}"
                )
            object.__setattr__(self, "width", int(self.intrinsics.width))
            object.__setattr__(self, "height", int(self.intrinsics.height))
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (is_int(v) and v > 0):
                raise ValueError(f"{owner}.{name} must be a positive int, got {v!r}")
            if v > MAX_IMAGE_SIDE:
                raise ValueError(
                    f"{owner}.{name}={v} exceeds the limit of {MAX_IMAGE_SIDE} pixels (GL framebuffers and "
                    "per-frame buffers are sized from it; a typo, or a size meant for another field?)"
                )
        if self.intrinsics is None and not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"{owner}.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        if not 0.0 < self.znear < self.zfar:
            raise ValueError(f"{owner}: need 0 < znear < zfar, got znear={self.znear}, zfar={self.zfar}")
        if self.platform not in _PLATFORMS:
            raise ValueError(f"{owner}.platform must be one of {_PLATFORMS}, got {self.platform!r}")
        if int(self.llvmpipe_threads) < 0:
            raise ValueError(f"{owner}.llvmpipe_threads must be >= 0, got {self.llvmpipe_threads}")
        if self.backend not in _BACKENDS:
            raise ValueError(f"{owner}.backend must be one of {_BACKENDS}, got {self.backend!r}")
        if self.lighting not in _LIGHTING:
            raise ValueError(f"{owner}.lighting must be one of {_LIGHTING}, got {self.lighting!r}")
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"{owner}.ambient must be in [0, 1], got {self.ambient}")
        if self.key_light_dir is not None:
            d = tuple(float(v) for v in self.key_light_dir)
            if len(d) != 3 or not math.isfinite(sum(d)) or math.hypot(*d) < 1e-9:
                raise ValueError(
                    f"{owner}.key_light_dir must be a non-zero 3-vector or None, got {self.key_light_dir}"
                )
            norm = math.hypot(*d)
            object.__setattr__(self, "key_light_dir", tuple(v / norm for v in d))
        if not (math.isfinite(self.key_light_strength) and self.key_light_strength >= 0.0):
            raise ValueError(f"{owner}.key_light_strength must be >= 0, got {self.key_light_strength}")
        if self.light_intensity < 0.0:
            raise ValueError(f"{owner}.light_intensity must be >= 0, got {self.light_intensity}")

    def camera_intrinsics(self) -> CameraIntrinsics:
        """The camera model: ``intrinsics`` when given, else square pixels from ``hfov_deg`` and the size."""
        if self.intrinsics is not None:
            return self.intrinsics
        return CameraIntrinsics.from_hfov(self.hfov_deg, int(self.width), int(self.height))


@dataclass(frozen=True)
class CameraConfig(RenderConfig):
    """The camera rig on the agent: ``num_cameras`` synchronised pinhole cameras at the agent's camera height.

    Every camera of the rig is the :class:`RenderConfig` these fields describe (the env renders with
    this object); the rig adds:

    Attributes:
        zfar: Far clipping plane, metres; farther surfaces read depth 0 (no hit). The env's default is
            10 m (:data:`ENV_ZFAR_M`), the renderer's and the data sets' 20 m (:data:`RENDER_ZFAR_M`).
        num_cameras: Cameras in the rig (4: yaw offsets 0, 90, 180, 270 deg, an indoor rig; the paper's
            multi-view setting is the nuScenes six-camera rig of ``GPOcc/Drive-v0``).
        yaw_offsets_deg: Yaw of each camera relative to the agent's heading, degrees, counter-clockwise;
            None spreads them evenly (0, 90, 180, 270 for four).
    """

    zfar: float = ENV_ZFAR_M
    num_cameras: int = 1
    yaw_offsets_deg: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (is_int(self.num_cameras) and self.num_cameras > 0):
            raise ValueError(f"CameraConfig.num_cameras must be a positive int, got {self.num_cameras!r}")
        if self.yaw_offsets_deg is not None:
            offsets = tuple(float(o) for o in self.yaw_offsets_deg)
            if len(offsets) != self.num_cameras:
                raise ValueError(
                    f"CameraConfig.yaw_offsets_deg has {len(offsets)} values for num_cameras={self.num_cameras}"
                )
            object.__setattr__(self, "yaw_offsets_deg", offsets)

    @property
    def yaw_offsets_rad(self) -> tuple[float, ...]:
        if self.yaw_offsets_deg is None:
            return tuple(2.0 * math.pi * i / self.num_cameras for i in range(self.num_cameras))
        return tuple(math.radians(o) for o in self.yaw_offsets_deg)
