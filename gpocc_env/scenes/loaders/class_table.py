"""The mapping from the label sets of public scans to our 11 classes (gpocc_env/core/classes.py).

One table, three vocabularies:

- ``nyu40``: NYU40 ids (ScanNet's ``*_vh_clean_2.labels.ply``; Matterport3D's ``nyu40id`` column);
- ``mpcat40``: Matterport3D's 40 categories (``mpcat40index``; HM3D and MP3D use them);
- free-text category names (Replica's ``class_name``, HM3D's ``semantic.txt``, raw MP3D categories)
  through the keyword rules of :class:`~gpocc_env.scenes.loaders.name_rules.NameRules`.

Users extend any of them with :meth:`ClassTable.extended` (or a loader's ``class_map`` option):
``{"nyu40": {39: 10}, "mpcat40": {"36": 10}, "names": {"kitchen island": 8}}``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from gpocc_env.core.classes import IGNORE, NUM_CLASSES, ClassId
from gpocc_env.scenes.loaders.name_rules import NameRules

_C = ClassId
# NYU40 id -> our class. The 11-class grouping of SSCNet (Song et al. 2017) for NYUv2, which
# MonoScene, ISO's Occ-ScanNet and EmbodiedOcc-ScanNet use: structure (door -> wall; blinds, curtain
# -> window; floor mat -> floor), the furniture classes kept (desk, counter -> table), storage
# furniture grouped (cabinet, bookshelf, shelves, dresser, night stand, refrigerator, other
# furniture), every small or other thing -> objects. Shower curtain, toilet, sink and bathtub have
# no 11-class home; like the SSC datasets we put them with objects. Id 0 (unannotated) is 255.
NYU40_TO_CLASS: dict[int, int] = {
    1: _C.WALL, 2: _C.FLOOR, 3: _C.FURNITURE, 4: _C.BED, 5: _C.CHAIR, 6: _C.SOFA, 7: _C.TABLE,
    8: _C.WALL, 9: _C.WINDOW, 10: _C.FURNITURE, 11: _C.OBJECTS, 12: _C.TABLE, 13: _C.WINDOW,
    14: _C.TABLE, 15: _C.FURNITURE, 16: _C.WINDOW, 17: _C.FURNITURE, 18: _C.OBJECTS, 19: _C.OBJECTS,
    20: _C.FLOOR, 21: _C.OBJECTS, 22: _C.CEILING, 23: _C.OBJECTS, 24: _C.FURNITURE, 25: _C.TVS,
    26: _C.OBJECTS, 27: _C.OBJECTS, 28: _C.OBJECTS, 29: _C.OBJECTS, 30: _C.OBJECTS, 31: _C.OBJECTS,
    32: _C.FURNITURE, 33: _C.OBJECTS, 34: _C.OBJECTS, 35: _C.OBJECTS, 36: _C.OBJECTS, 37: _C.OBJECTS,
    38: _C.OBJECTS, 39: _C.FURNITURE, 40: _C.OBJECTS,
}  # fmt: skip

# mpcat40 index -> our class (Matterport3D metadata/mpcat40.tsv: 1 wall, 2 floor, 3 chair, 4 door,
# 5 table, 6 picture, 7 cabinet, 8 cushion, 9 window, 10 sofa, 11 bed, 12 curtain, 13 chest of
# drawers, 14 plant, 15 sink, 16 stairs, 17 ceiling, 18 toilet, 19 stool, 20 towel, 21 mirror,
# 22 tv monitor, 23 shower, 24 column, 25 bathtub, 26 counter, 27 fireplace, 28 lighting, 29 beam,
# 30 railing, 31 shelving, 32 blinds, 33 gym equipment, 34 seating, 35 board panel, 36 furniture,
# 37 appliances, 38 clothes, 39 objects, 40 misc). 0 (void) and 41 (unlabeled) are 255. The same
# grouping as NYU40: doors, columns, beams and railings are structure (wall); curtains and blinds
# windows; stools and seating chairs; counters tables; storage furniture and appliances furniture.
MPCAT40_TO_CLASS: dict[int, int] = {
    1: _C.WALL, 2: _C.FLOOR, 3: _C.CHAIR, 4: _C.WALL, 5: _C.TABLE, 6: _C.OBJECTS, 7: _C.FURNITURE,
    8: _C.OBJECTS, 9: _C.WINDOW, 10: _C.SOFA, 11: _C.BED, 12: _C.WINDOW, 13: _C.FURNITURE,
    14: _C.OBJECTS, 15: _C.OBJECTS, 16: _C.FLOOR, 17: _C.CEILING, 18: _C.OBJECTS, 19: _C.CHAIR,
    20: _C.OBJECTS, 21: _C.OBJECTS, 22: _C.TVS, 23: _C.OBJECTS, 24: _C.WALL, 25: _C.OBJECTS,
    26: _C.TABLE, 27: _C.WALL, 28: _C.OBJECTS, 29: _C.WALL, 30: _C.WALL, 31: _C.FURNITURE,
    32: _C.WINDOW, 33: _C.OBJECTS, 34: _C.CHAIR, 35: _C.OBJECTS, 36: _C.FURNITURE, 37: _C.FURNITURE,
    38: _C.OBJECTS, 39: _C.OBJECTS, 40: _C.OBJECTS,
}  # fmt: skip
VOCABULARIES: tuple[str, ...] = ("nyu40", "mpcat40")
UNLABELLED_NAMES = frozenset({"", "void", "unlabeled", "unlabelled", "unknown", "undefined", "none"})


def _checked(vocabulary: str, table: Mapping[Any, Any]) -> dict[int, int]:
    out = {}
    for key, value in table.items():
        try:
            k, v = int(key), int(value)
        except (TypeError, ValueError) as err:
            raise ValueError(f"class_map[{vocabulary!r}]: {key!r}: {value!r} must be int: int") from err
        if not (1 <= v < NUM_CLASSES or v == IGNORE):
            raise ValueError(f"class_map[{vocabulary!r}][{k}] = {v}: classes are 1..11 or 255")
        out[k] = v
    return out


@dataclass(frozen=True)
class ClassTable:
    """Label id or category name -> our class (1..11, or 255 for unannotated / ignored).

    Attributes:
        ids: Per vocabulary (``"nyu40"``, ``"mpcat40"``), id -> class.
        names: Keyword rules for free-text names, and the class of names no rule matches.
    """

    ids: Mapping[str, Mapping[int, int]] = field(
        default_factory=lambda: MappingProxyType({"nyu40": NYU40_TO_CLASS, "mpcat40": MPCAT40_TO_CLASS})
    )
    names: NameRules = field(default_factory=NameRules)

    def class_of_id(self, vocabulary: str, label: int) -> int | None:
        """The class of ``label`` in ``vocabulary``; 255 for 0 (unannotated); None when not in the table."""
        if vocabulary not in self.ids:
            raise ValueError(f"ClassTable: unknown vocabulary {vocabulary!r}; known: {sorted(self.ids)}")
        if int(label) <= 0:
            return IGNORE
        return self.ids[vocabulary].get(int(label))

    def class_of_name(self, name: str) -> int:
        """The class of a free-text category; 255 for the unlabelled names (``void``, ``unknown``, ...)."""
        if " ".join(str(name).lower().replace("_", " ").split()) in UNLABELLED_NAMES:
            return IGNORE
        found = self.names.match(str(name))
        return self.names.unknown_class() if found is None else found

    def extended(self, class_map: Mapping[str, Mapping[Any, Any]] | None) -> ClassTable:
        """A copy with ``class_map``'s entries (``{"nyu40" | "mpcat40": {id: class}, "names": {keyword: class}}``)
        taking precedence over the built-in ones."""
        if not class_map:
            return self
        unknown = sorted(set(class_map) - {*self.ids, "names"})
        if unknown:
            raise ValueError(f"class_map: unknown vocabularies {unknown}; valid: {[*self.ids, 'names']}")
        ids = {k: dict(v) for k, v in self.ids.items()}
        for vocabulary, table in class_map.items():
            if vocabulary != "names":
                ids[vocabulary].update(_checked(vocabulary, table))
        names = self.names
        if "names" in class_map:
            names = names.with_rules({str(k).lower(): int(v) for k, v in class_map["names"].items()})
        return ClassTable(MappingProxyType(ids), names)
