"""Our data sets <-> the paper's layouts: export, import (into our shard format), and detection.

- :func:`export_dataset`: every sequence of a built data set (``manifest.json`` + shards) written as
  Occ-ScanNet and / or EmbodiedOcc-ScanNet (:func:`~perception.data.paper.world_aligned.paper_sequence`
  gives the world-aligned local grids these layouts use).
- :func:`import_dataset`: a folder of either layout turned into one of our data sets, so that
  training and evaluation read it unchanged. An Occ-ScanNet import has no scene grids; each
  sequence's scene grid is the world-aligned box around its frames' local grids, its labels those of
  the local grids (later frames win, unknown never overwrites), its observed masks recomputed from
  the depth.
- :func:`resolve_data_dir`: what ``--data-format`` of the training and evaluation CLIs calls.
"""

from __future__ import annotations

import argparse
import logging
import math
import shutil
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm import tqdm

from gpocc_env.core.classes import IGNORE
from gpocc_env.core.grid import LOCAL_GRID_SHAPE, VOXEL_SIZE, VoxelGridSpec
from gpocc_env.voxels import observed_mask
from perception.data.paper.embodiedocc import GLOBAL_DIR, read_embodiedocc, write_embodiedocc_scene
from perception.data.paper.occscannet import FRAMES_DIR, frame_name, read_occscannet, write_frame_files
from perception.data.paper.world_aligned import intrinsics_of, paper_sequence
from perception.data.sequence import SEQUENCE_KEYS
from perception.data.shards import (
    DATASET_FORMAT,
    DATASET_FORMAT_VERSION,
    MANIFEST_NAME,
    DatasetError,
    read_manifest,
    read_sequence,
    shard_name,
    write_manifest,
    write_shard,
)

logger = logging.getLogger(__name__)

DataFormat = Literal["auto", "gpocc", "occscannet", "embodiedocc"]
DATA_FORMATS: tuple[str, ...] = ("auto", "gpocc", "occscannet", "embodiedocc")
PAPER_FORMATS: tuple[str, ...] = ("occscannet", "embodiedocc")
SEQUENCES_PER_SHARD = 4


def detect_data_format(path: str | Path) -> str:
    """``"gpocc"`` (a ``manifest.json``), ``"embodiedocc"`` (``global_occ_package/``) or ``"occscannet"`` (``gathered_data/``)."""
    root = Path(path)
    if (root / MANIFEST_NAME).is_file():
        return "gpocc"
    if (root / GLOBAL_DIR).is_dir():
        return "embodiedocc"
    if (root / FRAMES_DIR).is_dir():
        return "occscannet"
    raise DatasetError(
        f"{root}: not a data set: no {MANIFEST_NAME} (ours), {GLOBAL_DIR}/ (EmbodiedOcc-ScanNet) or "
        f"{FRAMES_DIR}/ (Occ-ScanNet); pass --data-format"
    )


def _sequences(root: Path) -> list[tuple[int, Path]]:
    manifest = read_manifest(root)
    return sorted((int(s), root / e["file"]) for e in manifest["shards"] for s in e["sequences"])


def _scene_name(arrays: dict[str, np.ndarray], seen: dict[str, int]) -> str:
    """ScanNet-style ``scene<index>_<k>``: the split index of the scene, ``k`` counting its sequences."""
    base = f"scene{int(np.asarray(arrays['scene_index']).reshape(-1)[0]):04d}"
    k = seen.get(base, 0)
    seen[base] = k + 1
    return f"{base}_{k:02d}"


def export_dataset(
    data_dir: str | Path,
    out_dir: str | Path,
    formats: tuple[str, ...] = PAPER_FORMATS,
    phase: str = "train",
    progress: bool = True,
) -> Path:
    """Write the data set ``data_dir`` in the paper's layouts under ``out_dir`` (one root for both).

    Returns:
        ``out_dir``.
    """
    unknown = sorted(set(formats) - set(PAPER_FORMATS))
    if unknown or not formats:
        raise ValueError(f"export_dataset: formats must be some of {PAPER_FORMATS}, got {formats}")
    src, out = Path(data_dir), Path(out_dir)
    seqs = _sequences(src)
    frame_lines, scenes, seen = [], [], {}
    for seq, shard in tqdm(seqs, desc="export", disable=not progress):
        original = read_sequence(shard, seq)
        scene = _scene_name(original, seen)
        paper = paper_sequence(original)
        if "embodiedocc" in formats:
            write_embodiedocc_scene(out, scene, original, paper, phase)
        else:
            for i in range(len(paper["rgb"])):
                write_frame_files(out, scene, frame_name(i), original, paper, i)
        frame_lines += [f"{scene}/{frame_name(i)}" for i in range(len(paper["rgb"]))]
        scenes.append(scene)
    out.mkdir(parents=True, exist_ok=True)
    if "occscannet" in formats:
        (out / f"{phase}.txt").write_text("\n".join(frame_lines) + "\n")
    if "embodiedocc" in formats:
        (out / f"{phase}_online.txt").write_text("\n".join(scenes) + "\n")
    logger.info("exported %d sequences of %s to %s (%s)", len(seqs), src, out, ", ".join(formats))
    return out


def _fused_scene(frames: list[dict]) -> dict[str, np.ndarray]:
    """Scene arrays of an Occ-ScanNet sequence (see the module docstring)."""
    origins = np.stack([np.asarray(f["local_grid_to_world"])[:3, 3] for f in frames])
    extent = np.asarray(LOCAL_GRID_SHAPE) * VOXEL_SIZE
    lo = origins.min(axis=0)
    shape = tuple(math.ceil(round(float(v) / VOXEL_SIZE, 6)) for v in origins.max(axis=0) + extent - lo)
    grid = VoxelGridSpec(lo, VOXEL_SIZE, shape)  # type: ignore[arg-type]
    labels = np.full(shape, IGNORE, dtype=np.uint8)
    for f in frames:
        offset = np.round((np.asarray(f["local_grid_to_world"])[:3, 3] - lo) / VOXEL_SIZE).astype(int)
        local = np.asarray(f["local_labels"])
        view = labels[offset[0] : offset[0] + 60, offset[1] : offset[1] + 60, offset[2] : offset[2] + 36]
        known = local[: view.shape[0], : view.shape[1], : view.shape[2]]
        np.copyto(view, known, where=known != IGNORE)
    observed = []
    for f in frames:
        h, w = f["depth"].shape
        intr = intrinsics_of(f["intrinsics"], h, w)
        observed.append(
            np.packbits(
                observed_mask(grid, f["depth"], intr, np.asarray(f["cam_to_world"], np.float64)).reshape(-1)
            )
        )
    return {"scene_grid_to_world": grid.grid_to_world, "scene_shape": np.asarray(shape), "scene_labels": labels,
            "observed_bits": np.stack(observed)}  # fmt: skip


# The sequence keys every layout carries per frame (the scene grid and its labels exist only in EmbodiedOcc)
PER_FRAME_KEYS: tuple[str, ...] = (
    "rgb",
    "depth",
    "labels",
    "intrinsics",
    "cam_to_world",
    "local_grid_to_world",
    "local_labels",
    "frustum_bits",
)


def _sequence_arrays(
    frames: list[dict], scene_arrays: dict[str, np.ndarray], index: int
) -> dict[str, np.ndarray]:
    arrays = {k: np.stack([f[k] for f in frames]) for k in PER_FRAME_KEYS}
    arrays.update(scene_arrays)
    if "observed_bits" not in arrays:
        arrays["observed_bits"] = np.stack([f["observed_bits"] for f in frames])
    arrays["scene_index"] = np.asarray(index, dtype=np.int64)
    return {k: np.ascontiguousarray(arrays[k], dtype=dt) for k, dt in SEQUENCE_KEYS.items()}


def import_dataset(
    paper_dir: str | Path,
    out_dir: str | Path,
    data_format: str = "auto",
    phase: str = "train",
    frames_per_sequence: int | None = None,
    progress: bool = True,
) -> Path:
    """Turn a folder of the paper's layout into one of our data sets (``manifest.json`` + shards).

    Args:
        paper_dir: The layout's root folder.
        out_dir: Our data set folder (created; an older import there is replaced).
        data_format: ``"occscannet"``, ``"embodiedocc"`` or ``"auto"``.
        phase: Which split list to read (``<phase>.txt`` / ``<phase>_online.txt``).
        frames_per_sequence: Occ-ScanNet: frames per sequence (default 1: monocular frames).
            EmbodiedOcc-ScanNet: every scene's frames (the shortest scene's count; longer scenes are cut).
    """
    src, out = Path(paper_dir), Path(out_dir)
    fmt = detect_data_format(src) if data_format == "auto" else data_format
    if fmt not in PAPER_FORMATS:
        raise ValueError(f"import_dataset: {src} is a {fmt!r} data set; expected one of {PAPER_FORMATS}")
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    sequences: list[dict[str, np.ndarray]] = []
    if fmt == "occscannet":
        t = frames_per_sequence or 1
        for _, frames in tqdm(read_occscannet(src, phase, t), desc="import", disable=not progress):
            sequences.append(_sequence_arrays(frames, _fused_scene(frames), len(sequences)))
    else:
        scenes = list(read_embodiedocc(src, phase))
        if not scenes:
            raise DatasetError(f"{src}: lists no scenes for phase {phase!r}")
        t = frames_per_sequence or min(len(f) for _, _, f in scenes)
        for scene, scene_arrays, frames in tqdm(scenes, desc="import", disable=not progress):
            if len(frames) < t:
                raise DatasetError(f"{src}: scene {scene} has {len(frames)} frames, fewer than {t}")
            if len(frames) > t:
                logger.warning("%s: scene %s has %d frames; keeping the first %d", src, scene, len(frames), t)
            sequences.append(_sequence_arrays(frames[:t], scene_arrays, len(sequences)))
    if not sequences:
        raise DatasetError(f"{src}: no complete sequence of {t} frames for phase {phase!r}")
    h = int(sequences[0]["rgb"].shape[1])
    config = {"split": phase, "num_scenes": len(sequences), "frames_per_sequence": t, "image_size": h,
              "source_format": fmt, "source_dir": str(src.resolve())}  # fmt: skip
    write_sequences(out, sequences, config)
    logger.info("imported %d sequences of %d frames from %s (%s) into %s", len(sequences), t, src, fmt, out)
    return out


def write_sequences(out_dir: str | Path, sequences: list[dict[str, np.ndarray]], config: dict) -> Path:
    """Our data set of ``sequences`` (arrays of :data:`~perception.data.sequence.SEQUENCE_KEYS`) in ``out_dir``.

    ``config`` becomes the manifest's ``config`` (``split``, ``frames_per_sequence``, ``image_size``, ...).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    shards = []
    for s in range(0, len(sequences), SEQUENCES_PER_SHARD):
        chunk = {k: sequences[k] for k in range(s, min(s + SEQUENCES_PER_SHARD, len(sequences)))}
        name = shard_name(s // SEQUENCES_PER_SHARD)
        shards.append({"file": name, "sha256": write_shard(out / name, chunk), "sequences": sorted(chunk)})
    t = int(config["frames_per_sequence"])
    write_manifest(out, {"format": DATASET_FORMAT, "format_version": DATASET_FORMAT_VERSION, "complete": True,
                         "config": config, "num_sequences": len(sequences), "num_frames": len(sequences) * t,
                         "shards": shards})  # fmt: skip
    return out


def add_data_format_flags(parser: argparse.ArgumentParser, phase: str) -> None:
    """``--data-format``, ``--phase`` (default ``phase``) and ``--converted-data``: the flags of
    :func:`resolve_data_dir`, shared by the training and evaluation command lines."""
    parser.add_argument(
        "--data-format",
        default="auto",
        choices=list(DATA_FORMATS),
        help="layout of --data: ours (a manifest.json), Occ-ScanNet or EmbodiedOcc-ScanNet (imported into "
        "our format first, once); auto detects it",
    )
    parser.add_argument(
        "--phase", default=phase, help=f"split list of a paper layout to read (default: {phase})"
    )
    parser.add_argument(
        "--converted-data",
        default=None,
        help="where a paper layout is imported (default: <data>/gpocc_import_<phase>)",
    )


def resolve_data_dir(
    data_dir: str | Path,
    data_format: str = "auto",
    phase: str = "train",
    converted_dir: str | Path | None = None,
) -> str:
    """Our data set folder for ``data_dir``: itself when it is ours (or, with ``"auto"``, no layout at all:
    the training / evaluation checks then say what is missing), else its import under ``converted_dir``
    (default ``<data_dir>/gpocc_import_<phase>``; reused when a complete import of the same source is there)."""
    if data_format not in DATA_FORMATS:
        raise ValueError(f"--data-format must be one of {DATA_FORMATS}, got {data_format!r}")
    if data_format == "auto":
        try:
            fmt = detect_data_format(data_dir)
        except DatasetError:  # not a paper layout either: the caller's own checks name what is wrong
            return str(data_dir)
    else:
        fmt = data_format
    if fmt == "gpocc":
        return str(data_dir)
    target = Path(converted_dir) if converted_dir is not None else Path(data_dir) / f"gpocc_import_{phase}"
    try:
        config = read_manifest(target)["config"]
        if config.get("source_format") == fmt and config.get("source_dir") == str(Path(data_dir).resolve()):
            return str(target)
    except DatasetError:
        pass
    return str(import_dataset(data_dir, target, fmt, phase))
