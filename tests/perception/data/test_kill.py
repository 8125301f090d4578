"""A data build killed mid-way leaves no worker running and no shard written after the kill."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _children(pid: int) -> dict[int, str]:
    """``{pid: cmdline}`` of the live child processes of ``pid`` (Linux /proc)."""
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                out[int(stat.parent.name)] = (
                    (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
                )
        except (OSError, IndexError, ValueError):
            continue  # the process ended while we looked
    return out


def _alive(pids: list[int]) -> list[int]:
    alive = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(pid)
    return alive


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killing_the_builder_ends_its_workers_and_their_shards(tmp_path, sig):
    out = tmp_path / "data"
    cmd = [sys.executable, "-m", "perception.data.cli", "--split", "val", "--num-scenes", "6"]
    cmd += [
        "--sequences-per-shard",
        "1",
        "--frames-per-sequence",
        "8",
        "--image-size",
        "32",
        "--workers",
        "2",
        "--no-progress",
    ]
    env = {**os.environ, "PYOPENGL_PLATFORM": "egl"}
    proc = subprocess.Popen([*cmd, "--out-dir", str(out)], cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len([c for c in _children(proc.pid).values() if "spawn_main" in c]) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, "the workers never started"
            time.sleep(0.1)
        time.sleep(2.0)  # the workers are now inside their first shard
        children = list(_children(proc.pid))
        shards_at_kill = sorted(p.name for p in out.glob("shard_*.npz"))
        proc.send_signal(sig)
        proc.wait(timeout=30)
        # A worker killed with its parent goes at once; one still importing when the parent died
        # (spawned workers import the build's modules before the pool's initializer runs) ends when
        # its start-up reaches the initializer's orphan check: seconds, tens on a loaded machine.
        deadline = time.monotonic() + 60
        while _alive(children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _alive(children) == [], f"processes left after {sig.name}: {_alive(children)}"
        time.sleep(1.0)
        assert sorted(p.name for p in out.glob("shard_*.npz")) == shards_at_kill
        assert len(shards_at_kill) < 6  # the kill came before the build finished
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in _alive(list(_children(proc.pid))):
            os.kill(pid, signal.SIGKILL)


def test_temporaries_of_dead_builds_are_removed_and_live_ones_kept(tmp_path):
    from perception.data.build import _remove_stale_temporaries

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    stale = tmp_path / f".shard_00003.npz.{int(dead.stdout)}.tmp"
    live = tmp_path / f".manifest.json.{os.getpid()}.tmp"
    other = tmp_path / "notes.tmp"
    for p in (stale, live, other):
        p.write_text("x")
    _remove_stale_temporaries(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, other.name])
