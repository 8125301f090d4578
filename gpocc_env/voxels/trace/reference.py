"""The frame trace in numpy: the reference twin of the GL tracer (:mod:`.gl`), same interface, same state.

Each frame is traced once with :func:`~.raycast.cast_frame`; its hits and free-space samples mark
scene-grid voxels observed, its hit points in the floor band mark the explored-floor cells below
them (Active Neural SLAM's explored map), and with a label source its hits raise their voxel's
class by the voxelizer's priority rule (:mod:`gpocc_env.voxels.priority`: "the smaller, more
specific thing wins", order-free, as the GL tracer's atomic max).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gpocc_env.core.classes import EMPTY, IGNORE, NUM_CLASSES
from gpocc_env.core.frame import Frame
from gpocc_env.voxels.priority import priority_rank
from gpocc_env.voxels.trace.raycast import FrameVoxels, cast_frame
from gpocc_env.voxels.trace.spec import TraceSpec

_PRIORITY_RANK = np.array([priority_rank(c) for c in range(256)], dtype=np.int64)  # class id -> rank
_PRIORITY_RANK.setflags(write=False)


class NumpyVoxelTrace:
    """:class:`~.spec.VoxelTrace` on numpy arrays (see the module docstring).

    Args:
        spec: What to record.
    """

    draw_trace = None  # nothing is traced at draw time: record_captured traces the arrays

    def __init__(self, spec: TraceSpec) -> None:
        self.spec = spec
        grid = spec.grid
        self._observed = np.zeros(grid.num_voxels, dtype=bool)  # [X*Y*Z]
        self._labels = np.zeros(grid.num_voxels if spec.label_source != "none" else 0, dtype=np.uint8)
        self._explored = np.zeros(spec.floor_mask.shape, dtype=bool)  # [NX, NY], any cell of the raster
        truth = spec.ground_truth if spec.ground_truth is not None else np.zeros(0, dtype=np.uint8)
        self._truth = np.asarray(truth, dtype=np.uint8).reshape(-1)  # [X*Y*Z], label_source="ground_truth"
        self._has_floor = bool(spec.floor_mask.any())
        # What the latest traced frame observed. Holding it also keeps glibc from trimming the heap top
        # between steps, which otherwise made every step page-fault its temporaries in anew (measured
        # with getrusage over 200 steps of the bundled apartment, 128 x 128: ~500 minor faults and
        # ~1.1 ms of system time a step without it, ~90 and ~0.2 ms with it).
        self.last_frame: FrameVoxels | None = None

    @property
    def needs_label_images(self) -> bool:
        return self.spec.label_source == "image"

    def reset(self) -> None:
        self._observed[:] = False
        self._labels[:] = 0
        self._explored[:] = False

    def record_captured(self, frames: Sequence[Frame]) -> None:
        for frame in frames:
            self.trace_frame(frame)

    def trace_frame(self, frame: Frame) -> None:
        labels = frame.labels
        spec = self.spec
        if spec.label_source == "image" and labels is None:
            raise ValueError(
                "NumpyVoxelTrace.trace_frame: frame has no label image (Frame.labels is None); the "
                "oracle mapper needs the rendered labels (render modes must include 'labels')"
            )
        fv = self.last_frame = cast_frame(
            frame.depth, frame.intrinsics, frame.cam_to_world, spec.grid, spec.raycast
        )
        self._observed[fv.free_index] = True
        inside = fv.hit_index >= 0
        self._observed[fv.hit_index[inside]] = True
        if spec.label_source == "image":
            classes = np.asarray(labels).reshape(-1)[fv.hit_pixels]
            ok = inside & (classes != IGNORE) & (classes != EMPTY) & (classes < NUM_CLASSES)
            assign_by_priority(self._labels, fv.hit_index[ok], classes[ok])
        elif spec.label_source == "ground_truth":
            hit = fv.hit_index[inside]
            classes = self._truth[hit]
            ok = (classes != EMPTY) & (classes < NUM_CLASSES)
            assign_by_priority(self._labels, hit[ok], classes[ok])
        if self._has_floor:
            pts = fv.hit_points
            lo, hi = spec.floor_band
            band = (pts[:, 2] >= lo) & (pts[:, 2] <= hi)
            ij = np.floor((pts[band, :2] - spec.floor_origin) / spec.floor_cell).astype(np.int64)
            nx, ny = self._explored.shape
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
            self._explored[ij[ok, 0], ij[ok, 1]] = True

    # --- read-back ----------------------------------------------------------------------------
    def counts(self) -> tuple[int, int]:
        return int(np.count_nonzero(self._observed)), int(
            np.count_nonzero(self._explored & self.spec.floor_mask)
        )

    def observed(self) -> np.ndarray:
        return _view(self._observed, self.spec.grid.shape)

    def labels(self) -> np.ndarray:
        if self.spec.label_source == "none":
            return _view(np.zeros(self.spec.grid.num_voxels, dtype=np.uint8), self.spec.grid.shape)
        return _view(self._labels, self.spec.grid.shape)

    def explored(self) -> np.ndarray:
        out = self._explored & self.spec.floor_mask
        out.flags.writeable = False
        return out

    def columns(self) -> None:
        """None: the numpy trace keeps no column rasters (callers project :meth:`labels` / :meth:`observed`
        over the window they need, cheaper than a whole-grid raster every step)."""
        return None

    def release(self) -> None:
        pass


def _view(flat: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    view = flat.reshape(shape)
    view.flags.writeable = False
    return view


def assign_by_priority(
    state: np.ndarray,  # [X*Y*Z] uint8 per-voxel class, 0 = none
    index: np.ndarray,  # [N] int64 flat voxel index of each hit
    labels: np.ndarray,  # [N] uint8 class of each hit (1..11)
) -> None:
    """Raise each hit voxel's class to the highest-priority one among its state and its hits.

    Hits that outrank the voxel's class are sorted by rank (stable), so that each voxel's best hit is
    written last: NumPy's fancy assignment with repeated indices keeps the last value (it walks the
    index array in order for 1D assignments).
    """
    rank = _PRIORITY_RANK[labels]
    up = rank > _PRIORITY_RANK[state[index]]
    index, labels, rank = index[up], labels[up], rank[up]
    order = np.argsort(rank, kind="stable")
    state[index[order]] = labels[order]
