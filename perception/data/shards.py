"""Shard files and the manifest of a data set.

A shard ``shard_00000.npz`` holds a few sequences as ``seq<k>/<name>`` arrays (k = the sequence's
index in the data set). It is a deflated zip written with a fixed timestamp and a fixed member
order, so the same content always gives the same bytes, and the manifest's sha256 of each shard
both checks integrity and proves that two builds (any worker count) agree.

``manifest.json``::

    {"format": "gpocc-env/occ-dataset", "format_version": 1, "complete": true,
     "config": DatasetConfig.content_dict(), "num_sequences": N, "num_frames": N * T,
     "shards": [{"file": "shard_00000.npz", "sha256": "...", "sequences": [0, 1, 2, 3]}, ...]}
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from gpocc_env.core.files import sha256_of

DATASET_FORMAT = "gpocc-env/occ-dataset"
DATASET_FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class DatasetError(RuntimeError):
    """A data set folder, manifest or shard that cannot be used (the message names the file and the fix)."""


def shard_name(index: int) -> str:
    return f"shard_{index:05d}.npz"


def write_shard(path: Path, sequences: dict[int, dict[str, np.ndarray]]) -> str:
    """Write ``{sequence index: arrays}`` to ``path`` atomically; returns the file's sha256."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for k in sorted(sequences):
            for name, arr in sequences[k].items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
                info = zipfile.ZipInfo(f"seq{k:06d}/{name}.npy", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, buf.getvalue(), compresslevel=6)
    os.replace(tmp, path)
    return sha256_of(path)


def read_sequence(path: Path, sequence: int, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The arrays of ``sequence`` stored in shard ``path`` (``keys`` selects some).

    Raises:
        DatasetError: missing file, unreadable zip, or the sequence / key is not in it.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(
            f"data set shard {path} is missing; rebuild it with "
            f"`python -m perception.data.cli --out-dir {path.parent} --resume ...` (same options as the build)"
        )
    prefix = f"seq{sequence:06d}/"
    try:
        with np.load(path, allow_pickle=False) as data:
            names = [n for n in data.files if n.startswith(prefix)]
            if not names:
                raise DatasetError(
                    f"data set shard {path} holds no sequence {sequence}; the manifest does not match it"
                )
            wanted = [n for n in names if keys is None or n[len(prefix) :] in keys]
            out = {n[len(prefix) :]: data[n] for n in wanted}
    except DatasetError:
        raise
    except Exception as err:  # zip / npy errors: a truncated or overwritten file
        raise DatasetError(
            f"data set shard {path} is damaged ({type(err).__name__}: {err}); rebuild it with "
            f"`python -m perception.data.cli --out-dir {path.parent} --resume ...` (same options as the build)"
        ) from err
    if keys is not None and set(keys) - set(out):
        raise DatasetError(
            f"data set shard {path}, sequence {sequence}: missing arrays {sorted(set(keys) - set(out))}"
        )
    return out


# --- manifest ------------------------------------------------------------------------------------


def write_manifest(root: Path, manifest: dict[str, Any]) -> Path:
    path = Path(root) / MANIFEST_NAME
    tmp = path.with_name(f".{MANIFEST_NAME}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True))
    os.replace(tmp, path)
    return path


def read_manifest(root: Path) -> dict[str, Any]:
    """The manifest of data set folder ``root`` (checked for format and completeness).

    Raises:
        DatasetError: no manifest, unreadable, another format, or an unfinished build.
    """
    path = Path(root) / MANIFEST_NAME
    if not path.is_file():
        raise DatasetError(
            f"{root} is not a data set: {path} is missing (build one with `python -m perception.data.cli`)"
        )
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(
            f"{path} is not readable JSON ({err}); rebuild the data set with --resume"
        ) from err
    if manifest.get("format") != DATASET_FORMAT:
        raise DatasetError(
            f"{path} is not a gpocc-env occupancy data set manifest (format {manifest.get('format')!r})"
        )
    if manifest.get("format_version") != DATASET_FORMAT_VERSION:
        raise DatasetError(
            f"{path}: data set format version {manifest.get('format_version')} is not supported "
            f"(this code reads version {DATASET_FORMAT_VERSION}); rebuild it"
        )
    if not manifest.get("complete", False):
        raise DatasetError(f"{path}: the build of this data set did not finish; finish it with `--resume`")
    return manifest


def verify_shards(root: Path, manifest: dict[str, Any]) -> None:
    """Check every shard's presence and sha256 against the manifest (raises :class:`DatasetError`)."""
    for entry in manifest["shards"]:
        path = Path(root) / entry["file"]
        if not path.is_file():
            raise DatasetError(f"data set shard {path} is missing; rebuild it with --resume")
        if sha256_of(path) != entry["sha256"]:
            raise DatasetError(
                f"data set shard {path} is damaged (sha256 differs from {Path(root) / MANIFEST_NAME}); "
                "rebuild it with --resume"
            )
