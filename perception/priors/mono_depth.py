"""A monocular depth network beside the built-in backbone: the RGB prior with its own depth model.

The paper's RGB priors are large pretrained depth models (Depth-Anything-V2, VGGT; sec:ray) whose
depth the occupancy objective does not move. The built-in prior shares one small backbone between
the features and the depth, and the occupancy stages pull that depth away from the surfaces
(``benchmarks/results/perception.md``: its range error, 0.22-0.28 m, is the RGB model's first
limit). :class:`MonoDepthPrior` separates the two roles the way the sensor-depth prior does:

- the features come from the built-in backbone (the same weights as the RGB-D model, so its heads
  start trained);
- the range ``d`` comes from :class:`MonoDepthNet`, a U-Net that sees the image, the unit camera
  ray of every pixel (so a wider or narrower lens is not read as a larger or smaller room), the
  ray's world-up component (the camera's pitch and roll from gravity, which a robot has from its
  IMU), the camera's height above the floor and the horizontal distance at which each ray would
  meet the floor plane (the world frame has z up and the floor at z = 0, docs/architecture.md, as
  the local grid and the geometry features already assume; a robot knows its camera's mounting
  height). Not the yaw. Our addition, not the paper's.
- the network predicts the *horizontal* distance ``rho`` of the surface, and the range is
  ``d = rho / sqrt(1 - u^2)`` (``u`` the ray's world-up component): on the floor ``rho`` is the
  floor channel itself, and on a vertical surface (walls, the sides of furniture: most of a room)
  it is constant up the image column, so the network carries the distance of a wall's foot up the
  wall instead of learning a different range for every row.

The heads see ``d`` detached: only the depth loss trains the depth network (stage 0, and the depth
term of the occupancy stages), as a pretrained depth model would be trained on depth alone.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from perception.priors.base import PriorOutput
from perception.priors.builtin import BuiltinPrior, ConvNormAct, ResidualBlock
from perception.priors.floor_contact import ColumnFloorContact
from perception.priors.rays import camera_rays, scale_intrinsics

#: Input channels of :class:`MonoDepthNet`: normalised RGB, unit camera ray, the ray's world-up
#: component, the camera height, the floor's horizontal distance along the ray (:func:`mono_depth_inputs`).
MONO_DEPTH_INPUTS = 9
_HEIGHT_SCALE_M = 1.5  # a typical camera height: the height channel is about 1
_HORIZON = 1e-3  # rays with a world-up component above -_HORIZON never meet the floor
_MIN_HORIZONTAL = 0.1  # the horizontal part of a unit ray is clamped here (rays within 6 deg of vertical)
_MAX_CONTACT_ROWS = 256  # rows of the range grid the floor contact's offset bias covers (a 1024-px image)


def ray_up(
    rays: Tensor,  # [B, h, w, 3] unit rays, camera frame
    cam_to_world: Tensor,  # [B, 4, 4] OpenCV camera to world (z up)
) -> Tensor:  # -> [B, h, w]
    """The world-up component of every camera ray (its world z)."""
    return torch.einsum("bc,bhwc->bhw", cam_to_world[:, 2, :3].to(rays.dtype), rays)


def horizontal_norm(up: Tensor) -> Tensor:  # [...] world-up component of unit rays -> [...] in [0.1, 1]
    """``sqrt(1 - u^2)``: the length of a unit ray's horizontal part (range = horizontal distance / it)."""
    return (1.0 - up * up).clamp(min=_MIN_HORIZONTAL**2).sqrt()


def floor_distance(
    up: Tensor,  # [B, h, w] world-up component of each unit ray
    height: Tensor,  # [B] camera height above the floor, metres
    d_max: float = math.inf,
) -> tuple[Tensor, Tensor]:  # -> ([B, h, w] metres, d_max where the ray misses; [B, h, w] bool)
    """The horizontal distance ``z_c sqrt(1 - u^2) / -u`` at which each ray meets the floor z = 0.

    Returns the distance, clamped to ``d_max`` (and ``d_max`` where the ray does not go down), and
    where the ray meets the floor within ``d_max``.
    """
    height = height.to(up.dtype).view(-1, 1, 1)
    down = up < -_HORIZON
    dist = height * horizontal_norm(up) / (-up).clamp(min=_HORIZON)
    return torch.where(down, dist.clamp(max=d_max), torch.full_like(up, d_max)), down & (dist < d_max)


class MonoDepthNet(nn.Module):
    """U-Net ``[B, 9, H, W]`` -> a distance ``[B, 1, H/s, W/s]`` in (0, d_max) (the prior's horizontal one).

    Encoder stages at 1/2 ... 1/32 (a strided 3 x 3 convolution, then residual blocks), decoder back
    to ``1/s`` (``s = 2 ** (out_stage + 1)``: 4 by default, 2 with ``out_stage=0``) with the
    encoder's stage of the same resolution added (skip connections), so the distance keeps the
    edges of its grid while the deepest stage sees the whole image.

    Args:
        widths: Channels of the stages at 1/2, 1/4, 1/8, 1/16, 1/32.
        d_max: Bound of the distance, metres (``d_max * sigmoid``, as ``DepthHead``).
        initial_depth: Distance of the untrained network, metres.
        blocks: Residual blocks per encoder stage.
        out_stage: The encoder stage whose resolution the output has (0: 1/2, 1: 1/4).
    """

    def __init__(
        self,
        widths: tuple[int, ...],
        d_max: float,
        initial_depth: float = 2.5,
        blocks: int = 1,
        out_stage: int = 1,
    ) -> None:
        super().__init__()
        if len(widths) != 5:
            raise ValueError(f"MonoDepthNet: widths must be 5 stage widths, got {widths}")
        if out_stage not in (0, 1):
            raise ValueError(f"MonoDepthNet: out_stage must be 0 or 1, got {out_stage}")
        self.d_max = float(d_max)
        self.out_stage = int(out_stage)
        w = [int(x) for x in widths]
        self.encoder = nn.ModuleList(
            [nn.Sequential(ConvNormAct(MONO_DEPTH_INPUTS, w[0], 2), ConvNormAct(w[0], w[0]))]
        )
        for i in range(1, 5):
            self.encoder.append(
                nn.Sequential(ConvNormAct(w[i - 1], w[i], 2), *[ResidualBlock(w[i]) for _ in range(blocks)])
            )
        # decoder: 1/32 -> 1/16 -> ... -> the output stage, each an upsample, a 1 x 1 to the skip's
        # width, the skip added
        self.levels = tuple(range(3, self.out_stage - 1, -1))
        self.reduce = nn.ModuleList([nn.Conv2d(w[i + 1], w[i], 1) for i in self.levels])
        self.refine = nn.ModuleList(
            [nn.Sequential(ConvNormAct(w[i], w[i]), ResidualBlock(w[i])) for i in self.levels]
        )
        self.head = nn.Sequential(
            ConvNormAct(w[self.out_stage], w[self.out_stage]), nn.Conv2d(w[self.out_stage], 1, 1)
        )
        p = min(max(initial_depth / self.d_max, 1e-3), 1 - 1e-3)
        nn.init.constant_(self.head[-1].bias, math.log(p / (1 - p)))

    def forward(self, x: Tensor) -> Tensor:  # [B, 9, H, W] -> [B, 1, H/s, W/s] metres
        return self.distance(self.features(x))

    def distance(self, features: Tensor) -> Tensor:  # [B, C, H/s, W/s] -> [B, 1, H/s, W/s] metres
        """The head: the last features to the distance in (0, d_max)."""
        return self.d_max * torch.sigmoid(self.head(features))

    def features(self, x: Tensor) -> Tensor:  # [B, 9, H, W] -> [B, widths[out_stage], H/s, W/s]
        """The decoder's last feature map (what the head and :class:`ColumnFloorContact` read)."""
        skips = []
        for stage in self.encoder:
            x = stage(x)
            skips.append(x)
        x = skips[-1]
        for reduce, refine, level in zip(self.reduce, self.refine, self.levels, strict=True):
            skip = skips[level]
            x = refine(
                skip + F.interpolate(reduce(x), size=skip.shape[-2:], mode="bilinear", align_corners=False)
            )
        return x


def mono_depth_inputs(
    images: Tensor,  # [B, 3, H, W] normalised RGB
    intrinsics: Tensor,  # [B, 3, 3] pixels, full resolution
    cam_to_world: Tensor,  # [B, 4, 4] OpenCV camera to world (z up, floor at z = 0)
    d_max: float,
) -> Tensor:  # -> [B, 9, H, W]
    """The network's input channels.

    The image (3), the unit camera ray of every pixel (3), the ray's world-up component ``u`` (1),
    the camera height ``z_c / 1.5 m`` (1) and the horizontal distance ``z_c sqrt(1 - u^2) / -u``
    at which the ray meets the floor, as a fraction of ``d_max`` (1 where the ray does not go down
    to the floor within ``d_max``).
    """
    h, w = images.shape[-2:]
    dt = images.dtype
    rays = camera_rays(intrinsics.to(dt), h, w)  # [B, H, W, 3] camera
    up = ray_up(rays, cam_to_world)  # [B, H, W] world z of the ray
    height = cam_to_world[:, 2, 3].to(dt).view(-1, 1, 1).expand_as(up)  # [B, H, W] metres
    floor = floor_distance(up, cam_to_world[:, 2, 3], d_max)[0] / d_max
    return torch.cat(
        [
            images,
            rays.permute(0, 3, 1, 2),
            up.unsqueeze(1),
            (height / _HEIGHT_SCALE_M).unsqueeze(1),
            floor.unsqueeze(1),
        ],
        dim=1,
    )


class MonoDepthPrior(BuiltinPrior):
    """Built-in backbone features, range from :class:`MonoDepthNet` (RGB input; the pose: gravity, height).

    ``predicted_depth`` is the network's range, its horizontal distance over the ray's horizontal
    part (:func:`horizontal_norm`; the depth loss supervises the range); ``depth``, which
    places the anchors and feeds the heads, is the same range detached. The backbone's own depth
    head is kept (same weights as the other priors' checkpoints) and unused.
    """

    uses_pose = True

    def __init__(
        self,
        widths: tuple[int, int, int, int],
        out_channels: int,
        d_max: float,
        depth_widths: tuple[int, ...],
        downsample: int = 1,
        floor_contact: bool = False,
    ) -> None:
        super().__init__(widths, out_channels, d_max)
        if downsample not in (1, 2):
            raise ValueError(f"MonoDepthPrior: downsample must be 1 or 2, got {downsample}")
        self.downsample = int(downsample)
        # at half resolution the network decodes one stage further, to the same 1/4 grid of the image
        out_stage = 1 if downsample == 1 else 0
        self.depth_net = MonoDepthNet(depth_widths, d_max, out_stage=out_stage)
        self.floor_contact = (
            ColumnFloorContact(int(depth_widths[out_stage]), _MAX_CONTACT_ROWS) if floor_contact else None
        )

    def predict_range(
        self,
        images: Tensor,  # [B, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, 3, 3] pixels
        cam_to_world: Tensor,  # [B, 4, 4]
    ) -> Tensor:  # -> [B, 1, H/4, W/4] metres
        """The depth network's range (with gradients; stage 0 trains it through this)."""
        return self._range(self.normalize_images(images), intrinsics, cam_to_world)[0]

    def _range(
        self,
        normalized: Tensor,  # [B, 3, H, W] normalised RGB
        intrinsics: Tensor,  # [B, 3, 3] pixels
        cam_to_world: Tensor,  # [B, 4, 4]
    ) -> tuple[Tensor, Tensor | None]:  # -> [B, 1, H/4, W/4] metres; the floor contact's range or None
        """The range, and the floor contact's own range when the prior has one (its auxiliary loss)."""
        d_max = self.depth_net.d_max
        x = mono_depth_inputs(normalized, intrinsics, cam_to_world, d_max)
        if self.downsample > 1:  # every channel averaged over 2 x 2 pixels: 4x fewer pixels to convolve
            x = F.avg_pool2d(x, self.downsample)
        features = self.depth_net.features(x)
        rho = self.depth_net.distance(features)  # [B, 1, H/4, W/4] horizontal distance, metres
        h4, w4 = rho.shape[-2:]
        rays = camera_rays(scale_intrinsics(intrinsics.to(rho.dtype), h4 / normalized.shape[-2]), h4, w4)
        up = ray_up(rays, cam_to_world)  # [B, H/4, W/4]
        horizontal = horizontal_norm(up).unsqueeze(1)
        contact = None
        if self.floor_contact is not None:
            floor, usable = floor_distance(up, cam_to_world[:, 2, 3], d_max)
            rho, contact = self.floor_contact(features, rho, floor, usable)
            contact = (contact / horizontal).clamp(max=d_max)
        return (rho / horizontal).clamp(max=d_max), contact

    def forward(
        self,
        images: Tensor,  # [B, 3, H, W] RGB in [0, 1]
        intrinsics: Tensor,  # [B, 3, 3] pixels, full resolution
        depth: Tensor | None = None,  # [B, H, W] ignored (RGB input)
        quarter_extra: Tensor | None = None,  # [B, widths[1], H/4, W/4] added inside the backbone
        cam_to_world: Tensor | None = None,  # [B, 4, 4] OpenCV camera to world
    ) -> PriorOutput:
        if cam_to_world is None or cam_to_world.shape != (images.shape[0], 4, 4):
            got = None if cam_to_world is None else list(cam_to_world.shape)
            raise ValueError(
                f"MonoDepthPrior needs cam_to_world [{images.shape[0]}, 4, 4] (its depth reads the "
                f"gravity direction), got {got}"
            )
        self.check_images(images, "MonoDepthPrior")
        normalized = self.normalize_images(images)  # once, for the backbone and the depth network
        f2, f4 = self.backbone(normalized, quarter_extra)
        d, contact = self._range(normalized, intrinsics, cam_to_world)
        return PriorOutput(
            features=f2,
            features_quarter=f4,
            depth=d.detach(),
            depth_valid=d.new_ones(d.shape).bool(),
            predicted_depth=d,
            auxiliary_depth=contact,
        )
