"""The class sets and their colours: the 12 of Occ-ScanNet (indoor) and the 17 of SurroundOcc (outdoor).

Indoor ids: 0 empty, 1 ceiling, 2 floor, 3 wall, 4 window, 5 chair, 6 bed, 7 sofa, 8 table, 9 tvs,
10 furniture, 11 objects; 255 marks unknown / ignored voxels or pixels. The colours are the
paper's ``\\definecolor`` lines (gpocc_pp.tex, preamble). The outdoor set (:class:`OutdoorClassId`,
the driving scenes of :mod:`gpocc_env.scenes.streets`) has its own ids, names and colours, defined below.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Literal

import numpy as np


class ClassId(IntEnum):
    """Occupancy class ids (docs/architecture.md §3 "Classes")."""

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


# --- The outdoor class set: SurroundOcc's nuScenes labels (the paper's driving setting) -------------------


class OutdoorClassId(IntEnum):
    """Occupancy class ids of the driving scenes: SurroundOcc's 16 nuScenes classes + empty.

    The ids and their order are SurroundOcc's (``class_names`` of its nuScenes occupancy config);
    poles, signs and other street furniture are ``MANMADE`` as in nuScenes-lidarseg's ``static.manmade``.
    """

    EMPTY = 0
    BARRIER = 1
    BICYCLE = 2
    BUS = 3
    CAR = 4
    CONSTRUCTION_VEHICLE = 5
    MOTORCYCLE = 6
    PEDESTRIAN = 7
    TRAFFIC_CONE = 8
    TRAILER = 9
    TRUCK = 10
    DRIVEABLE_SURFACE = 11
    OTHER_FLAT = 12
    SIDEWALK = 13
    TERRAIN = 14
    MANMADE = 15
    VEGETATION = 16


OUTDOOR_NUM_CLASSES: int = 17  # empty + 16 semantic classes
OUTDOOR_CLASS_NAMES: tuple[str, ...] = tuple(c.name.lower() for c in OutdoorClassId)

# RGB uint8, index = class id: the paper's ``\definecolor{n...}`` lines (gpocc_pp.tex, preamble);
# empty is drawn light grey as in the indoor set.
OUTDOOR_CLASS_COLORS: np.ndarray = np.array(
    [
        [230, 230, 230],  # empty
        [255, 120, 50],  # barrier
        [255, 192, 203],  # bicycle
        [255, 255, 0],  # bus
        [0, 150, 245],  # car
        [0, 255, 255],  # construction vehicle
        [200, 180, 0],  # motorcycle
        [255, 0, 0],  # pedestrian
        [255, 240, 150],  # traffic cone
        [135, 60, 0],  # trailer
        [160, 32, 240],  # truck
        [255, 0, 255],  # driveable surface
        [139, 137, 137],  # other flat
        [75, 0, 75],  # sidewalk
        [150, 240, 80],  # terrain
        [213, 213, 213],  # manmade
        [0, 175, 0],  # vegetation
    ],
    dtype=np.uint8,
)
OUTDOOR_CLASS_COLORS.setflags(write=False)

# The classes that move or are moved (vehicles and people); the rest of the street is static.
OUTDOOR_DYNAMIC_CLASSES: tuple[int, ...] = tuple(
    int(c)
    for c in (
        OutdoorClassId.BICYCLE,
        OutdoorClassId.BUS,
        OutdoorClassId.CAR,
        OutdoorClassId.CONSTRUCTION_VEHICLE,
        OutdoorClassId.MOTORCYCLE,
        OutdoorClassId.PEDESTRIAN,
        OutdoorClassId.TRAILER,
        OutdoorClassId.TRUCK,
    )
)

ClassSetName = Literal["indoor", "outdoor"]
CLASS_SETS: tuple[str, ...] = ("indoor", "outdoor")


def num_classes(class_set: ClassSetName) -> int:
    """Classes of a set including empty: 12 (``"indoor"``, Occ-ScanNet) or 17 (``"outdoor"``, SurroundOcc)."""
    if class_set == "indoor":
        return NUM_CLASSES
    if class_set == "outdoor":
        return OUTDOOR_NUM_CLASSES
    raise ValueError(f"unknown class set {class_set!r}; valid sets are {list(CLASS_SETS)}")


def class_names(class_set: ClassSetName) -> tuple[str, ...]:
    """The names of a class set, index = class id."""
    num_classes(class_set)  # checks the name
    return CLASS_NAMES if class_set == "indoor" else OUTDOOR_CLASS_NAMES


def colorize_outdoor(labels: np.ndarray, ignore_color: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
    """:func:`colorize` with the outdoor colours (``[..., 3]`` uint8); ids >= 17 get ``ignore_color``."""
    labels = np.asarray(labels)
    out = np.empty((*labels.shape, 3), dtype=np.uint8)
    valid = labels < OUTDOOR_NUM_CLASSES
    out[valid] = OUTDOOR_CLASS_COLORS[labels[valid]]
    out[~valid] = ignore_color
    return out
