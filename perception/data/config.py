"""Typed configuration of a data set build.

A data set is ``num_scenes`` sequences, one per procedural scene of a split, each ``frames_per_sequence``
posed frames of a walk (the EmbodiedOcc-ScanNet layout: 30 frames per scene; every frame carries the
Occ-ScanNet local 60 x 60 x 36 ground truth and its frustum mask). The walk is the scripted one
(:mod:`perception.data.walk`) or that of a trained exploration policy
(:mod:`perception.data.policy_walk`, ``walk="policy"``): the "active data" of a policy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from gpocc_env.core.config import StrictConfig
from gpocc_env.render.config import RENDER_ZFAR_M, CameraConfig
from gpocc_env.scenes import SPLITS
from perception.data.randomize import DomainRandomization, SequenceDraw
from perception.data.shards import sha256_of

# Splits a data set can be built from: the generator's, and the hand-built foreign scenes
# (``gpocc_env.scenes.foreign``), which no generator seed makes.
FOREIGN_SPLIT = "foreign"
DataSplit = Literal["train", "val", "test", "foreign"]
# Where a sequence's camera poses come from: the scripted walk, or a trained policy's walk.
WalkSource = Literal["scripted", "policy"]
WALK_SOURCES: tuple[str, ...] = ("scripted", "policy")
# How the policy walk picks actions: drawn from the policy's distribution, or its most likely one.
PolicyActions = Literal["sample", "deterministic"]
POLICY_ACTIONS: tuple[str, ...] = ("sample", "deterministic")
# The fields of the policy walk; a scripted build's manifest leaves them out (DatasetConfig.content_dict).
POLICY_FIELDS: tuple[str, ...] = ("walk", "policy", "policy_actions", "policy_sha256")


@dataclass(frozen=True)
class DatasetConfig(StrictConfig):
    """What to build and where.

    Attributes:
        split: Scene split (``"train"``, ``"val"``, ``"test"``; :data:`gpocc_env.scenes.SPLITS`).
        num_scenes: Number of sequences (= scenes) to build.
        out_dir: Output folder (shards and ``manifest.json``).
        first_scene: Index of the first scene in the split (scene ``first_scene + i`` is sequence ``i``).
        frames_per_sequence: Posed frames per sequence (30, as EmbodiedOcc-ScanNet).
        image_size: Square image side, pixels.
        hfov_deg: Horizontal field of view, degrees (Habitat's 90).
        seed: Seed of the walks (start pose and turn choices); scenes come from their split index.
        sequences_per_shard: Sequences stored per shard file.
        workers: Worker processes (0 = build in this process). Results do not depend on it.
        camera_height: Camera height above the floor, metres.
        pitch_deg_range: ``(lo, hi)`` camera pitch drawn once per sequence, degrees (< 0 looks down).
        frames_between: Walk steps between two kept frames (1 = every step).
        randomize: Domain randomisation of every sequence (scene look and shape, light, camera;
            :mod:`perception.data.randomize`), or None (default) for the plain scenes. With it the
            camera height, pitch range and field of view above are replaced by its draws.
        walk: Where the camera poses come from: ``"scripted"`` (the forward-until-blocked walk,
            :func:`perception.data.walk.scripted_walk`) or ``"policy"`` (the walk of the trained
            policy ``policy`` in its env, :func:`perception.data.policy_walk.policy_walk`).
        policy: With ``walk="policy"``: a weights-only ``policy.pt`` of a training run (with its
            ``policy.json`` beside it and the run's ``train_config.json``, whose env the policy
            walks, in its folder or the one above); stored as an absolute path.
        policy_actions: With ``walk="policy"``: ``"sample"`` (default; actions drawn from the
            policy's distribution with the sequence's seeded generator, as in training) or
            ``"deterministic"`` (its most likely action).
        policy_sha256: The sha256 of the ``policy`` file: filled in from the file when None; when
            given (a manifest's config gives it), the file must still have it, so that a resumed
            build or a worker never mixes the walks of two policies.
    """

    split: DataSplit
    num_scenes: int
    out_dir: str
    first_scene: int = 0
    frames_per_sequence: int = 30
    image_size: int = 128
    hfov_deg: float = 90.0
    seed: int = 0
    sequences_per_shard: int = 4
    workers: int = 0
    camera_height: float = 1.5
    pitch_deg_range: tuple[float, float] = (-20.0, 0.0)
    frames_between: int = 2
    randomize: DomainRandomization | None = None
    walk: WalkSource = "scripted"
    policy: str | None = None
    policy_actions: PolicyActions = "sample"
    policy_sha256: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out_dir", str(self.out_dir))
        object.__setattr__(self, "pitch_deg_range", tuple(float(p) for p in self.pitch_deg_range))
        if isinstance(self.randomize, dict):
            object.__setattr__(self, "randomize", DomainRandomization.from_dict(self.randomize))
        if self.randomize is not None and not isinstance(self.randomize, DomainRandomization):
            raise TypeError(
                f"DatasetConfig.randomize must be a DomainRandomization or None, got {self.randomize!r}"
            )
        if self.split not in (*SPLITS, FOREIGN_SPLIT):
            raise ValueError(
                f"DatasetConfig.split must be one of {sorted((*SPLITS, FOREIGN_SPLIT))}, got {self.split!r}"
            )
        for name in (
            "num_scenes",
            "frames_per_sequence",
            "image_size",
            "sequences_per_shard",
            "frames_between",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"DatasetConfig.{name} must be a positive int, got {v!r}")
        for name in ("first_scene", "seed", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"DatasetConfig.{name} must be a non-negative int, got {v!r}")
        available = split_size(self.split)
        if self.first_scene + self.num_scenes > available:
            raise ValueError(
                f"DatasetConfig: scenes {self.first_scene}..{self.first_scene + self.num_scenes - 1} exceed "
                f"split {self.split!r} ({available} scenes)"
            )
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"DatasetConfig.hfov_deg must be in (0, 180), got {self.hfov_deg}")
        if not self.camera_height > 0:
            raise ValueError(f"DatasetConfig.camera_height must be positive, got {self.camera_height}")
        lo, hi = self.pitch_deg_range if len(self.pitch_deg_range) == 2 else (1.0, 0.0)
        if not (-45.0 <= lo <= hi <= 45.0):
            raise ValueError(
                f"DatasetConfig.pitch_deg_range must be (lo, hi) with -45 <= lo <= hi <= 45, got {self.pitch_deg_range}"
            )
        self._check_walk()

    def _check_walk(self) -> None:
        """The walk fields agree; with ``walk="policy"`` the policy's files are there and unchanged."""
        if self.walk not in WALK_SOURCES:
            raise ValueError(f"DatasetConfig.walk must be one of {list(WALK_SOURCES)}, got {self.walk!r}")
        if self.policy_actions not in POLICY_ACTIONS:
            raise ValueError(
                f"DatasetConfig.policy_actions must be one of {list(POLICY_ACTIONS)}, got {self.policy_actions!r}"
            )
        if self.walk == "scripted":
            for name, default in (("policy", None), ("policy_actions", "sample"), ("policy_sha256", None)):
                if getattr(self, name) != default:
                    raise ValueError(
                        f"DatasetConfig.{name} is set but walk is 'scripted'; pass walk='policy' "
                        f"(--walk policy) to build from a policy's walk, or leave {name} out"
                    )
            return
        if not self.policy:
            raise ValueError(
                "DatasetConfig.walk='policy' needs policy, the policy.pt of a training run (--policy PATH)"
            )
        from perception.data.policy_walk import check_policy_files  # lazy: loads the agents package

        path = check_policy_files(self.policy)
        object.__setattr__(self, "policy", str(path))
        sha = sha256_of(path)
        if self.policy_sha256 is not None and self.policy_sha256 != sha:
            raise ValueError(
                f"DatasetConfig.policy_sha256: {path} has sha256 {sha}, not {self.policy_sha256} (the policy "
                "file changed since this data set was started); build the new policy into another --out-dir"
            )
        object.__setattr__(self, "policy_sha256", sha)

    @property
    def num_shards(self) -> int:
        return -(-self.num_scenes // self.sequences_per_shard)

    def shard_sequences(self, shard: int) -> range:
        """Sequence indices stored in shard ``shard``."""
        start = shard * self.sequences_per_shard
        return range(start, min(start + self.sequences_per_shard, self.num_scenes))

    def content_dict(self) -> dict[str, Any]:
        """The fields that decide the shards' bytes (``workers`` and ``out_dir`` do not).

        ``randomize`` is left out when None, and the walk fields (:data:`POLICY_FIELDS`) with the
        scripted walk, so a plain build's manifest is the one builds made before the options
        existed. With ``walk="policy"`` the policy's path and sha256 are in it: a resumed build
        with another policy file is refused (:func:`perception.data.build.build_dataset`).
        """
        d = self.to_dict()
        d.pop("workers")
        d.pop("out_dir")
        if d["randomize"] is None:
            d.pop("randomize")
        if self.walk == "scripted":
            for name in POLICY_FIELDS:
                d.pop(name)
        return d

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["pitch_deg_range"] = list(self.pitch_deg_range)
        d["randomize"] = None if self.randomize is None else self.randomize.to_dict()
        return d

    def camera(self, draw: SequenceDraw | None = None) -> CameraConfig:
        """The camera every frame of a sequence is rendered with: the env's rig class (one camera) with
        the data sets' own values, ``image_size`` square pixels, ``hfov_deg`` and the renderer's far
        plane :data:`~gpocc_env.render.config.RENDER_ZFAR_M` (20 m; the env's rig clips at 10 m, but
        the shipped checkpoints were trained and evaluated on data rendered to 20 m); with a domain
        randomisation ``draw``, its field of view and lights."""
        size = self.image_size
        if draw is None:
            return CameraConfig(width=size, height=size, hfov_deg=self.hfov_deg, zfar=RENDER_ZFAR_M)
        return CameraConfig(
            width=size,
            height=size,
            hfov_deg=draw.hfov_deg,
            zfar=RENDER_ZFAR_M,
            ambient=draw.ambient,
            key_light_dir=draw.light_dir,
            key_light_strength=draw.light_strength,
        )

    @property
    def out_path(self) -> Path:
        return Path(self.out_dir)


def split_size(split: str) -> int:
    """Scenes in ``split``: a generator split's seed range, or the foreign scenes' count."""
    if split == FOREIGN_SPLIT:
        from gpocc_env.scenes.foreign import FOREIGN_SCENES

        return len(FOREIGN_SCENES)
    return len(SPLITS[split])
