"""Readers of the public scan layouts (ScanNet, Replica, HM3D-Semantics, Matterport3D) and of unlabelled meshes.

:func:`detect_format` tells the layout from a path and its neighbours; each reader returns a
:class:`~gpocc_env.scenes.scene.SemanticScene` in the world frame (z up, metres).
"""

from __future__ import annotations

from pathlib import Path

from gpocc_env.scenes.loaders.scans.hm3d import hm3d_files, load_hm3d
from gpocc_env.scenes.loaders.scans.matterport import load_matterport
from gpocc_env.scenes.loaders.scans.replica import load_replica, replica_root
from gpocc_env.scenes.loaders.scans.scannet import COLOR_SUFFIX, LABELS_SUFFIX, load_labelled_ply
from gpocc_env.scenes.loaders.scans.unlabelled import load_unlabelled

MESH_SUFFIXES = (".glb", ".gltf", ".obj")


def detect_format(path: Path) -> str:
    """The layout of ``path``: ``"replica"``, ``"hm3d"``, ``"mp3d"``, ``"scannet"``, ``"labelled_ply"`` or ``"mesh"``.

    Replica: a folder (or its ``mesh.ply``) with ``habitat/mesh_semantic.ply``; HM3D: a GLB with an
    ``<id>.semantic.glb`` beside it; Matterport3D: a PLY inside ``house_segmentations/``; ScanNet:
    ``*_vh_clean_2.labels.ply`` or ``*_vh_clean_2.ply``; any other PLY is a labelled PLY; GLB / glTF
    / OBJ are named-node meshes.
    """
    if replica_root(path) is not None:
        return "replica"
    suffix = path.suffix.lower()
    if suffix == ".glb" and hm3d_files(path) is not None:
        return "hm3d"
    if suffix == ".ply":
        if path.parent.name == "house_segmentations":
            return "mp3d"
        if path.name.endswith((LABELS_SUFFIX, COLOR_SUFFIX)):
            return "scannet"
        return "labelled_ply"
    return "mesh"


__all__ = [
    "MESH_SUFFIXES",
    "detect_format",
    "load_hm3d",
    "load_labelled_ply",
    "load_matterport",
    "load_replica",
    "load_unlabelled",
]
