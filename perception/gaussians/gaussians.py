"""A typed container of semantic 3D Gaussians (paper "Preliminaries", Gaussian Representation).

Each primitive has a mean, per-axis standard deviations (scales), a rotation (unit quaternion,
w x y z), an opacity and 11 semantic logits over the non-empty classes 1..11 (docs/architecture.md,
"Classes"). Covariance is ``Sigma = R S^2 R^T`` with ``S = diag(scales)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import torch
from torch import Tensor

from perception.gaussians.quaternions import normalize, quat_multiply, quat_to_rotmat, rotmat_to_quat

NUM_SEMANTIC_CLASSES: int = 11  # classes 1..11; class 0 (empty) is implied by low occupancy
# The semantic widths of the class sets of gpocc_env.core.classes (indoor 11, outdoor 16), kept here
# as numbers because this package imports nothing outside perception (a test checks they agree).
SEMANTIC_WIDTHS: tuple[int, ...] = (NUM_SEMANTIC_CLASSES, 16)
DEFAULT_PRUNE_TAU: float = 0.01  # paper sec:gs2occ, tau = 0.01


@dataclass
class Gaussians:
    """A set of ``N`` semantic Gaussians in one frame (the camera or the world frame).

    Attributes:
        means: ``[N, 3]`` centres, metres, in the frame the caller names.
        scales: ``[N, 3]`` standard deviations along the Gaussian's own axes, metres (> 0).
        rotations: ``[N, 4]`` unit quaternions (w, x, y, z), Gaussian-to-frame rotation.
        opacities: ``[N]`` in [0, 1].
        semantics: ``[N, 11]`` logits over classes 1..11 (``[N, 16]`` over the outdoor classes 1..16).
    """

    means: Tensor  # [N, 3] frame
    scales: Tensor  # [N, 3] metres
    rotations: Tensor  # [N, 4] (w, x, y, z)
    opacities: Tensor  # [N]
    semantics: Tensor  # [N, 11] logits

    def tensors(self) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``(means, scales, rotations, opacities, semantics)``, in the constructor's order."""
        return self.means, self.scales, self.rotations, self.opacities, self.semantics

    # --- checks ---------------------------------------------------------------------------------
    def validate(self) -> Gaussians:
        """Check shapes, dtypes and devices agree; raise ``ValueError`` naming the field otherwise.

        Returns:
            ``self``, so calls can be chained.
        """
        n = self.means.shape[0] if self.means.ndim >= 1 else -1
        expected = {
            "means": (n, 3),
            "scales": (n, 3),
            "rotations": (n, 4),
            "opacities": (n,),
            "semantics": (n, NUM_SEMANTIC_CLASSES),
        }
        width = self.semantics.shape[-1] if isinstance(self.semantics, Tensor) else 0
        if width in SEMANTIC_WIDTHS:  # the class set's width (indoor 11, outdoor 16)
            expected["semantics"] = (n, width)
        for name, shape in expected.items():
            t = getattr(self, name)
            if not isinstance(t, Tensor):
                raise ValueError(f"Gaussians.{name} must be a torch.Tensor, got {type(t).__name__}")
            if tuple(t.shape) != shape:
                raise ValueError(
                    f"Gaussians.{name} must have shape {list(shape)} (N = {n} from means), got {list(t.shape)}"
                )
            if not t.is_floating_point():
                raise ValueError(f"Gaussians.{name} must be floating point, got {t.dtype}")
            if t.dtype != self.means.dtype:
                raise ValueError(f"Gaussians.{name} has dtype {t.dtype}, means has {self.means.dtype}")
            if t.device != self.means.device:
                raise ValueError(f"Gaussians.{name} is on {t.device}, means is on {self.means.device}")
        return self

    # --- construction ---------------------------------------------------------------------------
    @staticmethod
    def empty(device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> Gaussians:
        """A set with no Gaussians."""
        z = lambda *s: torch.zeros(*s, device=device, dtype=dtype)  # noqa: E731
        rot = z(0, 4)
        return Gaussians(z(0, 3), z(0, 3), rot, z(0), z(0, NUM_SEMANTIC_CLASSES))

    @staticmethod
    def cat(items: Sequence[Gaussians]) -> Gaussians:
        """Concatenate sets (same dtype and device); an empty sequence is an error."""
        if len(items) == 0:
            raise ValueError("Gaussians.cat needs at least one Gaussians set (use Gaussians.empty())")
        return Gaussians(
            **{f.name: torch.cat([getattr(g, f.name) for g in items]) for f in fields(Gaussians)}
        )

    # --- container protocol ---------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.means.shape[0])

    def __getitem__(self, index: Tensor | slice | int | Sequence[int]) -> Gaussians:
        """Select by boolean mask ``[N]``, integer index tensor/list, slice or a single int (kept 1-long)."""
        if isinstance(index, int):
            index = slice(index, index + 1 if index != -1 else None)
        if isinstance(index, Tensor) and index.dtype == torch.bool and tuple(index.shape) != (len(self),):
            raise ValueError(f"Gaussians mask must have shape [{len(self)}], got {list(index.shape)}")
        return Gaussians(**{f.name: getattr(self, f.name)[index] for f in fields(Gaussians)})

    def to(self, *args, **kwargs) -> Gaussians:
        """Move / cast every field, with the same arguments as ``Tensor.to``."""
        return Gaussians(**{f.name: getattr(self, f.name).to(*args, **kwargs) for f in fields(Gaussians)})

    def detach(self) -> Gaussians:
        """The same Gaussians cut from the autograd graph."""
        return Gaussians(**{f.name: getattr(self, f.name).detach() for f in fields(Gaussians)})

    @property
    def device(self) -> torch.device:
        return self.means.device

    @property
    def dtype(self) -> torch.dtype:
        return self.means.dtype

    # --- geometry -------------------------------------------------------------------------------
    def transform(self, T: Tensor) -> Gaussians:  # T: [4, 4] source frame (camera) -> target (world)
        """Apply a rigid transform: means are rotated and translated, rotations composed (R_T * R_i).

        Args:
            T: ``[4, 4]`` rigid transform (e.g. camera-to-world pose); a numpy array is accepted.

        Returns:
            The Gaussians in the target frame (scales, opacities and semantics unchanged).
        """
        T = torch.as_tensor(T, dtype=self.dtype, device=self.device)
        if tuple(T.shape) != (4, 4):
            raise ValueError(f"Gaussians.transform expects a [4, 4] matrix, got {list(T.shape)}")
        R, t = T[:3, :3], T[:3, 3]
        if not torch.allclose(R @ R.T, torch.eye(3, dtype=R.dtype, device=R.device), atol=1e-4):
            raise ValueError(
                "Gaussians.transform: the 3x3 block of T is not a rotation (rigid transforms only)"
            )
        q_T = rotmat_to_quat(R).expand(len(self), 4)
        return Gaussians(
            means=self.means @ R.T + t,
            scales=self.scales,
            rotations=normalize(quat_multiply(q_T, self.rotations)),
            opacities=self.opacities,
            semantics=self.semantics,
        )

    def rotation_matrices(self) -> Tensor:  # -> [N, 3, 3]
        return quat_to_rotmat(self.rotations)

    def covariances(self) -> Tensor:  # -> [N, 3, 3] = R S^2 R^T
        """Covariances ``R S^2 R^T`` in the Gaussians' frame."""
        R = self.rotation_matrices()
        return (R * self.scales.square().unsqueeze(-2)) @ R.transpose(-1, -2)

    def semantic_probs(self) -> Tensor:  # -> [N, 11]
        """Softmax of the semantic logits over classes 1..11."""
        return torch.softmax(self.semantics, dim=-1)

    def confidence(self) -> Tensor:  # -> [N]
        """Top-1 semantic confidence ``p`` (max softmax probability), the memory's fusion weight (sec:online)."""
        return self.semantic_probs().amax(dim=-1)

    def prune(self, tau: float = DEFAULT_PRUNE_TAU) -> Gaussians:
        """Keep the Gaussians with opacity ``>= tau`` (sec:gs2occ discards ``a_i < tau``)."""
        return self[self.opacities >= tau]
