"""Domain randomisation of a data set's sequences: the scene, the light and the camera, per sequence.

Opt-in (``DatasetConfig.randomize``). Each sequence draws its randomisation from its own stream,
seeded by ``(seed, sequence, RANDOMIZE_STREAM)``, so that the walk's stream and the generator's are
the ones a plain build uses; a build without it is byte-identical to one made before this module
existed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpocc_env.core.config import StrictConfig
from gpocc_env.scenes.randomize import SceneRandomization

RANDOMIZE_STREAM = 0xD0  # third word of the randomisation's seed sequence


def _check_range(name: str, lo_hi: tuple[float, float], lo_bound: float, hi_bound: float) -> None:
    lo, hi = lo_hi
    if not lo_bound <= lo <= hi <= hi_bound:
        raise ValueError(
            f"DomainRandomization.{name} must satisfy {lo_bound} <= min <= max <= {hi_bound}, got {lo_hi}"
        )


@dataclass(frozen=True)
class DomainRandomization(StrictConfig):
    """What a randomised data set varies per sequence.

    Attributes:
        probability: Chance that a sequence is randomised at all; the others are the plain
            sequences a build without randomisation makes (a mix keeps the plain look in training).
        scene: Appearance, proportions, clutter and pillars (:class:`SceneRandomization`).
        camera_height: ``(min, max)`` camera height above the floor, metres.
        pitch_deg: ``(min, max)`` camera pitch, degrees (< 0 looks down); replaces the data set's range.
        hfov_deg: ``(min, max)`` horizontal field of view, degrees.
        ambient: ``(min, max)`` ambient share of the baked lighting.
        light_strength: ``(min, max)`` scale of the key light's diffuse term.
        light_elevation_deg: ``(min, max)`` elevation of the key light above the horizon, degrees
            (its azimuth is uniform).
    """

    probability: float = 1.0
    scene: SceneRandomization = field(default_factory=SceneRandomization)
    camera_height: tuple[float, float] = (1.0, 1.8)
    pitch_deg: tuple[float, float] = (-35.0, 10.0)
    hfov_deg: tuple[float, float] = (60.0, 100.0)
    ambient: tuple[float, float] = (0.15, 0.6)
    light_strength: tuple[float, float] = (0.5, 1.3)
    light_elevation_deg: tuple[float, float] = (10.0, 90.0)

    def __post_init__(self) -> None:
        if isinstance(self.scene, dict):
            object.__setattr__(self, "scene", SceneRandomization.from_dict(self.scene))
        if not isinstance(self.scene, SceneRandomization):
            raise TypeError(f"DomainRandomization.scene must be a SceneRandomization, got {type(self.scene)}")
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"DomainRandomization.probability must be in [0, 1], got {self.probability}")
        for name in (
            "camera_height",
            "pitch_deg",
            "hfov_deg",
            "ambient",
            "light_strength",
            "light_elevation_deg",
        ):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        _check_range("camera_height", self.camera_height, 0.2, 3.0)
        _check_range("pitch_deg", self.pitch_deg, -45.0, 45.0)
        _check_range("hfov_deg", self.hfov_deg, 20.0, 150.0)
        _check_range("ambient", self.ambient, 0.0, 1.0)
        _check_range("light_strength", self.light_strength, 0.0, 3.0)
        _check_range("light_elevation_deg", self.light_elevation_deg, -90.0, 90.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-native fields (tuples as lists), the inverse of :meth:`from_dict`."""
        return json_native(dataclasses.asdict(self))


def json_native(value: Any) -> Any:
    """``value`` with tuples turned into lists, recursively (what a JSON round trip gives)."""
    if isinstance(value, dict):
        return {k: json_native(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_native(v) for v in value]
    return value


@dataclass(frozen=True)
class SequenceDraw:
    """One sequence's draw: camera and light settings (the scene is drawn from ``rng`` afterwards)."""

    camera_height: float
    pitch_rad: float
    hfov_deg: float
    ambient: float
    light_dir: tuple[float, float, float]
    light_strength: float


def randomization_rng(seed: int, sequence: int) -> np.random.Generator:
    """The randomisation's own stream for a sequence (never the walk's or the generator's)."""
    return np.random.default_rng([int(seed), int(sequence), RANDOMIZE_STREAM])


def draw_sequence(rng: np.random.Generator, config: DomainRandomization) -> SequenceDraw:
    """Camera and light of one sequence, drawn from ``rng`` in a fixed order."""
    height = float(rng.uniform(*config.camera_height))
    pitch = math.radians(float(rng.uniform(*config.pitch_deg)))
    hfov = float(rng.uniform(*config.hfov_deg))
    ambient = float(rng.uniform(*config.ambient))
    strength = float(rng.uniform(*config.light_strength))
    azimuth = float(rng.uniform(-math.pi, math.pi))
    elevation = math.radians(float(rng.uniform(*config.light_elevation_deg)))
    light = (
        math.cos(elevation) * math.cos(azimuth),
        math.cos(elevation) * math.sin(azimuth),
        math.sin(elevation),
    )
    return SequenceDraw(height, pitch, hfov, ambient, light, strength)
