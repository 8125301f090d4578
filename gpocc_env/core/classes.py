"""The 12 occupancy classes of Occ-ScanNet / EmbodiedOcc-ScanNet and their colours.

Ids: 0 empty, 1 ceiling, 2 floor, 3 wall, 4 window, 5 chair, 6 bed, 7 sofa, 8 table, 9 tvs,
10 furniture, 11 objects; 255 marks unknown / ignored voxels or pixels. The colours are the
paper's ``\\definecolor`` lines (gpocc_pp.tex, preamble).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class ClassId(IntEnum):
    """Occupancy class ids (design.md, "Classes")."""

    EMPTY = 0
    CEILING = 1
    FLOOR = 2
    WALL = 3
    WINDOW = 4
    CHAIR = 5
    BED = 6
    SOFA = 7
    TABLE = 8
    TVS = 9
    FURNITURE = 10
    OBJECTS = 11


EMPTY: int = int(ClassId.EMPTY)
IGNORE: int = 255
NUM_CLASSES: int = 12  # empty + 11 semantic classes
NUM_SEMANTIC_CLASSES: int = 11  # the classes a Gaussian's semantic logits cover (ids 1..11)

CLASS_NAMES: tuple[str, ...] = tuple(c.name.lower() for c in ClassId)

# RGB uint8, index = class id; empty is drawn light grey.
CLASS_COLORS: np.ndarray = np.array(
    [
        [230, 230, 230],  # empty
        [214, 38, 40],  # ceiling
        [43, 160, 4],  # floor
        [158, 216, 229],  # wall
        [114, 158, 206],  # window
        [204, 204, 91],  # chair
        [255, 186, 119],  # bed
        [147, 102, 188],  # sofa
        [30, 119, 181],  # table
        [160, 188, 33],  # tvs
        [255, 127, 12],  # furniture
        [196, 175, 214],  # objects
    ],
    dtype=np.uint8,
)
CLASS_COLORS.setflags(write=False)


def colorize(labels: np.ndarray, ignore_color: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
    """Map an integer label array of any shape to RGB uint8 (``[..., 3]``); 255 gets ``ignore_color``."""
    labels = np.asarray(labels)
    out = np.empty((*labels.shape, 3), dtype=np.uint8)
    valid = labels < NUM_CLASSES
    out[valid] = CLASS_COLORS[labels[valid]]
    out[~valid] = ignore_color
    return out
