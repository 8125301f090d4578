"""The paper's data layouts (Occ-ScanNet, EmbodiedOcc-ScanNet): readers, writers, and conversion to ours.

:func:`export_dataset` writes our procedural sequences in those layouts; :func:`import_dataset`
reads them into our shard format; :func:`resolve_data_dir` is the ``--data-format`` hook of the
training and evaluation command lines. The conventions (axis swap, labels, grid origin, pixel
centres) are in :mod:`perception.data.paper.layout_io`.
"""

from __future__ import annotations

from perception.data.paper.convert import (
    DATA_FORMATS,
    PAPER_FORMATS,
    add_data_format_flags,
    detect_data_format,
    export_dataset,
    import_dataset,
    resolve_data_dir,
)
from perception.data.paper.world_aligned import paper_sequence

__all__ = [
    "DATA_FORMATS",
    "PAPER_FORMATS",
    "add_data_format_flags",
    "detect_data_format",
    "export_dataset",
    "import_dataset",
    "paper_sequence",
    "resolve_data_dir",
]
