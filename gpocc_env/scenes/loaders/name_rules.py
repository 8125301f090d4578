"""Mapping node / object names of scene files to classes with ordered keyword rules.

A name is lower-cased, split into words (at non-letters / digits and at camelCase humps) and
matched against the rules in order; the first rule whose keyword occurs wins. Keywords of three
letters or fewer (``tv``, ``rug``) must be a whole word so that ``"tvstand"`` or ``"drug"`` are
not taken for them; longer keywords may be part of a word (``"tabletop"`` is a table).

The default English rules follow the NYU40 -> 11-class grouping the PLY loader uses (doors count as
wall, curtains and blinds as window, counters and desks as table, rugs and mats as floor, pillows,
lamps, pictures and books as objects); specific names come before the general words inside them
(``nightstand`` before ``bed``, ``floor lamp`` before ``floor``, ``tv stand`` before ``tv``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from gpocc_env.core.classes import IGNORE, NUM_CLASSES, ClassId

UnknownPolicy = Literal["objects", "ignore"]

_C = ClassId
DEFAULT_RULES: tuple[tuple[str, int], ...] = tuple(
    (keyword, int(class_id))
    for keyword, class_id in (
        # specific compounds first
        ("nightstand", _C.FURNITURE),
        ("night stand", _C.FURNITURE),
        ("bedside table", _C.FURNITURE),
        ("bedside", _C.FURNITURE),
        ("tv stand", _C.FURNITURE),
        ("tvstand", _C.FURNITURE),
        ("tv cabinet", _C.FURNITURE),
        ("media console", _C.FURNITURE),
        ("bookshelf", _C.FURNITURE),
        ("bookcase", _C.FURNITURE),
        ("floor lamp", _C.OBJECTS),
        ("table lamp", _C.OBJECTS),
        ("desk lamp", _C.OBJECTS),
        ("ceiling lamp", _C.OBJECTS),
        ("ceiling light", _C.OBJECTS),
        ("ceiling fan", _C.OBJECTS),
        ("wall lamp", _C.OBJECTS),
        ("wall clock", _C.OBJECTS),
        ("wall art", _C.OBJECTS),
        ("window sill", _C.WINDOW),
        ("window frame", _C.WINDOW),
        ("door frame", _C.WALL),
        ("doorframe", _C.WALL),
        ("sofa bed", _C.SOFA),
        ("bed frame", _C.BED),
        ("armchair", _C.CHAIR),
        ("coffee table", _C.TABLE),
        ("lamp", _C.OBJECTS),
        ("pillow", _C.OBJECTS),
        ("cushion", _C.OBJECTS),
        ("picture", _C.OBJECTS),
        ("painting", _C.OBJECTS),
        ("poster", _C.OBJECTS),
        ("frame", _C.OBJECTS),
        ("book", _C.OBJECTS),
        ("vase", _C.OBJECTS),
        ("plant", _C.OBJECTS),
        ("clock", _C.OBJECTS),
        ("mirror", _C.OBJECTS),
        # the 11 classes
        ("ceiling", _C.CEILING),
        ("floor", _C.FLOOR),
        ("ground", _C.FLOOR),
        ("carpet", _C.FLOOR),
        ("rug", _C.FLOOR),
        ("mat", _C.FLOOR),
        ("window", _C.WINDOW),
        ("curtain", _C.WINDOW),
        ("blind", _C.WINDOW),
        ("glass pane", _C.WINDOW),
        ("wall", _C.WALL),
        ("door", _C.WALL),
        ("column", _C.WALL),
        ("pillar", _C.WALL),
        ("beam", _C.WALL),
        ("chair", _C.CHAIR),
        ("stool", _C.CHAIR),
        ("bench", _C.CHAIR),
        ("seat", _C.CHAIR),
        ("sofa", _C.SOFA),
        ("couch", _C.SOFA),
        ("loveseat", _C.SOFA),
        ("settee", _C.SOFA),
        ("bed", _C.BED),
        ("mattress", _C.BED),
        ("headboard", _C.BED),
        ("table", _C.TABLE),
        ("desk", _C.TABLE),
        ("counter", _C.TABLE),
        ("television", _C.TVS),
        ("tv", _C.TVS),
        ("monitor", _C.TVS),
        ("screen", _C.TVS),
        ("display", _C.TVS),
        ("cabinet", _C.FURNITURE),
        ("cupboard", _C.FURNITURE),
        ("wardrobe", _C.FURNITURE),
        ("closet", _C.FURNITURE),
        ("dresser", _C.FURNITURE),
        ("drawer", _C.FURNITURE),
        ("shelf", _C.FURNITURE),
        ("shelves", _C.FURNITURE),
        ("sideboard", _C.FURNITURE),
        ("refrigerator", _C.FURNITURE),
        ("fridge", _C.FURNITURE),
        ("furniture", _C.FURNITURE),
        ("box", _C.OBJECTS),
        ("object", _C.OBJECTS),
        ("decor", _C.OBJECTS),
        ("bottle", _C.OBJECTS),
    )
)


def name_words(name: str) -> str:
    """``" chair 01 "``: the lower-case words of a name joined by spaces, padded with spaces."""
    spaced = re.sub(r"(?<=[a-z])(?=[A-Z])", " ", name)
    words = re.split(r"[^a-z0-9]+", spaced.lower())
    return " " + " ".join(w for w in words if w) + " "


@dataclass(frozen=True)
class NameRules:
    """Ordered ``(keyword, class_id)`` rules plus what to do with names no rule matches.

    Attributes:
        rules: Keywords (lower case, words separated by single spaces) and the class 1..11 each gives.
        unknown: ``"objects"``: unmatched names become class 11 (objects); ``"ignore"``: they become
            255 (unknown; the voxelizer and metrics skip them).
    """

    rules: tuple[tuple[str, int], ...] = DEFAULT_RULES
    unknown: UnknownPolicy = "objects"

    def __post_init__(self) -> None:
        if self.unknown not in ("objects", "ignore"):
            raise ValueError(f"NameRules.unknown must be 'objects' or 'ignore', got {self.unknown!r}")
        for keyword, class_id in self.rules:
            if not isinstance(keyword, str) or keyword != " ".join(keyword.lower().split()) or not keyword:
                raise ValueError(f"NameRules: keyword {keyword!r} must be non-empty lower-case words")
            if not 1 <= int(class_id) < NUM_CLASSES:
                raise ValueError(
                    f"NameRules: keyword {keyword!r} maps to class {class_id}; classes are 1..11"
                )

    def match(self, name: str) -> int | None:
        """The class of the first rule ``name`` matches, or None."""
        words = name_words(name)
        for keyword, class_id in self.rules:
            needle = f" {keyword} " if len(keyword) <= 3 else keyword
            if needle in words:
                return int(class_id)
        return None

    def unknown_class(self) -> int:
        """The class unmatched names get."""
        return int(ClassId.OBJECTS) if self.unknown == "objects" else IGNORE

    def with_rules(self, extra: dict[str, int], first: bool = True) -> NameRules:
        """A copy with ``extra`` keyword rules added before (``first``) or after the current ones."""
        added = tuple((k.lower(), int(v)) for k, v in extra.items())
        return NameRules(added + self.rules if first else self.rules + added, self.unknown)
