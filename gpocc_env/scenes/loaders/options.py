"""The options of a scene-file load, as one typed config that the env, ``reset`` and the CLIs pass on.

``gym.make("GPOcc/Explore-v0", scene="room.ply", scene_options={"up_axis": "y", "unit_scale": 0.01})``,
``env.reset(options={"scene": "scan.glb", "scene_options": {...}})`` and
``python -m gpocc_env.cli.tour --scene room.ply --scene-options '{"format": "geometry"}'`` all end here.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from gpocc_env.core.config import StrictConfig, is_number
from gpocc_env.scenes.loaders.class_table import ClassTable
from gpocc_env.scenes.loaders.name_rules import NameRules, UnknownPolicy

SceneFormat = Literal["auto", "mesh", "labelled_ply", "scannet", "replica", "hm3d", "mp3d", "geometry"]
SCENE_FORMATS: tuple[str, ...] = (
    "auto",
    "mesh",
    "labelled_ply",
    "scannet",
    "replica",
    "hm3d",
    "mp3d",
    "geometry",
)
UpAxisOption = Literal["z", "y", "auto"]
UnlabelledPolicy = Literal["geometry", "error"]


@dataclass(frozen=True)
class SceneLoadOptions(StrictConfig):
    """How a scene file is read (every field JSON-friendly, so that configs and command lines can give it).

    Attributes:
        format: ``"auto"`` detects the layout from the path and its neighbours (Replica's ``habitat/``
            folder, HM3D's ``.semantic.glb`` / ``.semantic.txt``, Matterport3D's ``house_segmentations``,
            ScanNet's ``_vh_clean_2``); ``"mesh"``: GLB / glTF / OBJ classes from node names;
            ``"labelled_ply"``: a PLY with a label property; ``"geometry"``: no labels at all, classes
            from normals and heights.
        up_axis: The file's up axis; None takes the format's convention (y for glTF / OBJ, z for scans);
            ``"auto"`` tries both and keeps the one whose floor faces up at the bottom of the scene.
        unit_scale: Metres per file unit (0.01 for centimetres).
        label_field: The PLY label property (``"label"``: ScanNet).
        extra_rules: Name keyword -> class rules tried before the built-in ones.
        unknown: What unmatched names become: ``"objects"`` (11) or ``"ignore"`` (255).
        class_map: Extra entries of the class table, ``{"nyu40" | "mpcat40": {id: class}, "names": {...}}``.
        unlabelled: A mesh without labels loads from its geometry (``"geometry"``, with a warning) or
            is an error (``"error"``).
        category_mapping: Matterport3D's ``category_mapping.tsv`` when it is not next to the house.
    """

    format: SceneFormat = "auto"
    up_axis: UpAxisOption | None = None
    unit_scale: float = 1.0
    label_field: str = "label"
    extra_rules: Mapping[str, int] | None = None
    unknown: UnknownPolicy = "objects"
    class_map: Mapping[str, Mapping[Any, Any]] | None = None
    unlabelled: UnlabelledPolicy = "geometry"
    category_mapping: str | None = None
    _table: ClassTable = field(default=None, init=False, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.format not in SCENE_FORMATS:
            raise ValueError(f"scene_options.format must be one of {SCENE_FORMATS}, got {self.format!r}")
        if self.up_axis not in (None, "z", "y", "auto"):
            raise ValueError(f"scene_options.up_axis must be 'z', 'y', 'auto' or None, got {self.up_axis!r}")
        if not (is_number(self.unit_scale) and np.isfinite(self.unit_scale) and self.unit_scale > 0):
            raise ValueError(
                f"scene_options.unit_scale must be a positive number of metres per unit, got {self.unit_scale!r}"
            )
        if self.unlabelled not in ("geometry", "error"):
            raise ValueError(
                f"scene_options.unlabelled must be 'geometry' or 'error', got {self.unlabelled!r}"
            )
        if not isinstance(self.label_field, str) or not self.label_field:
            raise ValueError(f"scene_options.label_field must be a property name, got {self.label_field!r}")
        rules = NameRules(unknown=self.unknown)  # checks ``unknown``
        if self.extra_rules:
            rules = rules.with_rules(dict(self.extra_rules))
        object.__setattr__(self, "_table", ClassTable(names=rules).extended(self.class_map))

    @property
    def table(self) -> ClassTable:
        """The class table with ``extra_rules``, ``unknown`` and ``class_map`` applied."""
        return self._table

    @property
    def rules(self) -> NameRules:
        return self._table.names

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "_table"}

    def cache_key(self) -> str:
        """A string that is equal for equal options (the env's scene cache keys on it)."""
        return json.dumps(self.to_dict(), sort_keys=True, default=str)
