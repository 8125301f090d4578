"""Loading labelled PLY meshes: ScanNet's ``*_vh_clean_2.labels.ply`` layout (kept for the old entry point).

The reading itself is :func:`gpocc_env.scenes.loaders.scans.scannet.load_labelled_ply`; the NYU40
table is :data:`gpocc_env.scenes.loaders.class_table.NYU40_TO_CLASS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from gpocc_env.scenes.loaders.class_table import NYU40_TO_CLASS
from gpocc_env.scenes.loaders.common import AxisOptions, check_file
from gpocc_env.scenes.loaders.name_rules import NameRules
from gpocc_env.scenes.loaders.options import SceneLoadOptions
from gpocc_env.scenes.loaders.scans.scannet import load_labelled_ply
from gpocc_env.scenes.scene import SemanticScene

UNANNOTATED = 0


def load_labeled_ply(
    path: str | Path,
    axes: AxisOptions | None = None,
    label_field: str = "label",
    label_map: Mapping[int, int] | None = None,
    rules: NameRules | None = None,
) -> SemanticScene:
    """Load a PLY mesh with a per-vertex (or per-face) integer label property.

    Args:
        path: The ``.ply`` file.
        axes: Up axis and unit; z up in metres (ScanNet's convention) by default.
        label_field: Name of the label property.
        label_map: Label -> class 1..11 (or 255); NYU40 by default.
        rules: Only its ``unknown`` policy is used (labels missing from the map: objects or 255).

    Raises:
        SceneLoadError: Unreadable file, no faces, or no label property.
    """
    path = check_file(path, (".ply",))
    axes = AxisOptions("z") if axes is None else axes
    options = SceneLoadOptions(
        format="labelled_ply",
        unit_scale=axes.unit_scale,
        label_field=label_field,
        unknown=(rules or NameRules()).unknown,
        unlabelled="error",
    )
    return load_labelled_ply(path, options, axes.up_axis, label_map)


__all__ = ["NYU40_TO_CLASS", "UNANNOTATED", "load_labeled_ply"]
