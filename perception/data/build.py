"""``build_dataset``: render the sequences of a split into shards, in worker processes, resumably.

Each shard is built by one task that needs only the config and the shard index (a worker builds
its own scenes and renderer: spawn-safe, no GL context crosses a process), so shard bytes do not
depend on the worker count. After every finished shard the manifest is rewritten with
``complete: false``; a build started with ``resume=True`` keeps every listed shard whose sha256
still matches and rebuilds the rest.

Workers die with the process that started them: each one asks the kernel for SIGKILL when its
parent dies (Linux ``PR_SET_PDEATHSIG``; elsewhere a thread polls the parent's pid), so a build
killed with SIGTERM or SIGKILL leaves no worker writing shards after it. Temporary shard files of
dead processes are removed when the next build of the folder starts.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import logging
import multiprocessing as mp
import os
import re
import signal
import threading
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from perception.data.config import DatasetConfig
from perception.data.sequence import build_sequence
from perception.data.shards import (
    DATASET_FORMAT,
    DATASET_FORMAT_VERSION,
    MANIFEST_NAME,
    DatasetError,
    read_manifest,
    sha256_of,
    shard_name,
    write_manifest,
    write_shard,
)

logger = logging.getLogger(__name__)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_TEMPORARY = re.compile(r"^\.(shard_\d+\.npz|manifest\.json)\.(?P<pid>\d+)\.tmp$")


def _exit_if_orphaned(parent_pid: int) -> None:
    if os.getppid() != parent_pid:
        os._exit(1)  # no cleanup: the parent is gone and nothing this process holds is wanted


def _die_with_parent(parent_pid: int) -> None:
    """Pool initializer: end this worker when the process that started it dies (module docstring)."""
    libc_name = ctypes.util.find_library("c")
    prctl = getattr(ctypes.CDLL(libc_name, use_errno=True), "prctl", None) if libc_name else None
    if prctl is not None and prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
        _exit_if_orphaned(parent_pid)  # the parent may have died before prctl took effect
        return

    def watch() -> None:
        while True:
            _exit_if_orphaned(parent_pid)
            time.sleep(0.5)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _remove_stale_temporaries(root: Path) -> None:
    """Delete temporary shard / manifest files left by builds whose process is gone."""
    for path in root.iterdir():
        match = _TEMPORARY.match(path.name)
        if match and not _pid_alive(int(match["pid"])):
            logger.info("removing %s, left by a build that was killed", path)
            path.unlink(missing_ok=True)


def _build_shard(args: tuple[dict[str, Any], int]) -> tuple[int, str, list[int], float]:
    """Worker task: build shard ``index`` of the config given as a dict (picklable, spawn-safe)."""
    config_dict, index = args
    config = DatasetConfig.from_dict(config_dict)
    t0 = time.perf_counter()
    seqs = {s: build_sequence(config, s) for s in config.shard_sequences(index)}
    sha = write_shard(config.out_path / shard_name(index), seqs)
    return index, sha, sorted(seqs), time.perf_counter() - t0


def _without_num_scenes(config: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k != "num_scenes"}


def _previous_shards(config: DatasetConfig) -> dict[int, dict[str, Any]]:
    """Shards of an earlier (partial or complete) build in ``out_dir`` whose files still match."""
    path = config.out_path / MANIFEST_NAME
    if not path.is_file():
        return {}
    try:
        old = json.loads(path.read_text())
    except ValueError as err:
        raise DatasetError(f"{path} is not readable JSON ({err}); delete it to rebuild from scratch") from err
    new = config.content_dict()
    old_config = dict(old.get("config") or {})
    # Growing (or shrinking) ``num_scenes`` keeps every shard whose sequences are unchanged: a shard's
    # bytes depend only on the other fields and on the sequences it holds.
    if _without_num_scenes(old_config) != _without_num_scenes(new):
        raise DatasetError(
            f"{config.out_path} holds a data set built with another config; use another --out or delete it. "
            f"old: {old.get('config')}, new: {new}"
        )
    keep = {}
    for entry in old.get("shards", []):
        f = config.out_path / entry["file"]
        index = int(entry["index"])
        if list(entry.get("sequences", [])) != list(config.shard_sequences(index)):
            logger.info(
                "shard %s holds other sequences at num_scenes=%d: rebuilding it", f, config.num_scenes
            )
        elif f.is_file() and sha256_of(f) == entry["sha256"]:
            keep[index] = entry
        else:
            logger.warning("shard %s is missing or damaged: rebuilding it", f)
    return keep


def _manifest(config: DatasetConfig, shards: dict[int, dict[str, Any]], complete: bool) -> dict[str, Any]:
    return {
        "format": DATASET_FORMAT,
        "format_version": DATASET_FORMAT_VERSION,
        "complete": complete,
        "config": config.content_dict(),
        "num_sequences": sum(len(e["sequences"]) for e in shards.values()),
        "num_frames": sum(len(e["sequences"]) for e in shards.values()) * config.frames_per_sequence,
        "shards": [shards[i] for i in sorted(shards)],
    }


def build_dataset(config: DatasetConfig, resume: bool = False, progress: bool = True) -> Path:
    """Build (or finish) the data set ``config`` describes.

    Args:
        config: What to build.
        resume: Keep the valid shards of an earlier build in ``out_dir`` (same config) and build the rest.
            Without it an existing manifest in ``out_dir`` is an error.
        progress: Show a tqdm bar over shards.

    Returns:
        Path of the written ``manifest.json``.
    """
    root = config.out_path
    if (root / MANIFEST_NAME).exists() and not resume:
        raise DatasetError(
            f"{root} already holds a data set; pass resume=True (--resume) to finish or check it"
        )
    root.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(root)
    done = _previous_shards(config) if resume else {}
    todo = [i for i in range(config.num_shards) if i not in done]
    logger.info("data set %s: %d shards kept, %d to build", root, len(done), len(todo))
    write_manifest(root, _manifest(config, done, complete=False))
    tasks = [(config.to_dict(), i) for i in todo]
    bar = tqdm(
        total=config.num_shards,
        initial=len(done),
        desc=f"build {config.split}",
        unit="shard",
        disable=not progress,
    )
    t0 = time.perf_counter()

    def record(result: tuple[int, str, list[int], float]) -> None:
        index, sha, seqs, seconds = result
        done[index] = {"index": index, "file": shard_name(index), "sha256": sha, "sequences": seqs}
        write_manifest(root, _manifest(config, done, complete=False))
        bar.update(1)
        bar.set_postfix(s_per_shard=f"{seconds:.1f}")

    try:
        if config.workers == 0 or len(tasks) <= 1:
            for task in tasks:
                record(_build_shard(task))
        else:
            ctx = mp.get_context("spawn")
            workers = min(config.workers, len(tasks))
            with ctx.Pool(workers, initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
                for result in pool.imap_unordered(_build_shard, tasks):
                    record(result)
    finally:
        bar.close()
    path = write_manifest(root, _manifest(config, done, complete=True))
    logger.info("built %s in %.1f s", path, time.perf_counter() - t0)
    return path


def load_config(root: str | Path, workers: int = 0) -> DatasetConfig:
    """The :class:`DatasetConfig` of a built data set folder (its manifest's config at ``root``)."""
    manifest = read_manifest(Path(root))
    return DatasetConfig.from_dict({**manifest["config"], "out_dir": str(root), "workers": workers})
