"""Benchmark: what the walks of two or more data sets show, sequence by sequence (scripted vs a policy's walk).

For each data set folder (``NAME=PATH``) and each of its first ``--max-sequences`` sequences:
the path length of the kept camera poses (metres, xy), the distinct kept positions, the scene-grid
voxels the frames observed (the union of the ``observed_bits`` masks, what the embodied protocol
scores) and the share of the scene's occupied voxels among them. Printed as a Markdown table of the
means (and the per-scene figures with ``--per-sequence``); ``--png`` draws each sequence's walk of
every data set over the scene's top-down occupancy. Only the shards are read: no model, no env.

Run (the data sets built with the same split, scenes and seed, e.g. the README's "Active data")::

    .venv/bin/python benchmarks/compare_walks.py scripted=/work/gpocc_data/train8 \
        active=/work/gpocc_data/train8_active --png walks.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gpocc_env.core.classes import EMPTY, IGNORE, ClassId
from gpocc_env.core.grid import VOXEL_SIZE
from perception.data.sequence import unpack_mask
from perception.data.shards import read_manifest, read_sequence

KEYS = ("cam_to_world", "observed_bits", "scene_labels", "scene_shape", "scene_index")


def walk_figures(arrays: dict[str, np.ndarray]) -> dict[str, float]:
    """The figures of one decoded sequence (module docstring)."""
    xy = arrays["cam_to_world"][:, :2, 3].astype(np.float64)  # [T, 2] world metres
    shape = tuple(int(s) for s in arrays["scene_shape"])
    observed = unpack_mask(arrays["observed_bits"], shape).any(axis=0)  # [X, Y, Z] scene grid
    labels = arrays["scene_labels"]
    occupied = (labels != EMPTY) & (labels != IGNORE)
    return {
        "path_m": float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()),
        "positions": float(len(np.unique(np.round(xy, 3), axis=0))),
        "observed_voxels": float(observed.sum()),
        "occupied_seen": float((observed & occupied).sum() / max(int(occupied.sum()), 1)),
    }


def _sequences(root: Path, limit: int | None) -> list[tuple[int, Path]]:
    manifest = read_manifest(root)
    out = [(int(s), root / e["file"]) for e in manifest["shards"] for s in e["sequences"]]
    return sorted(out)[:limit]


def _draw(path: Path, data: dict[str, Path], sequences: list[int]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(sequences)
    fig, axes = plt.subplots(1, n, figsize=(4 * n, 4), squeeze=False)
    for ax, s in zip(axes[0], sequences, strict=True):
        first = True
        for name, root in data.items():
            shard = dict(_sequences(root, None))[s]
            arrays = read_sequence(shard, s, (*KEYS, "scene_grid_to_world"))
            if first:  # the scene's walls and furniture, top-down, in world metres
                labels = arrays["scene_labels"]
                solid = (labels != EMPTY) & (labels != IGNORE) & (labels != ClassId.FLOOR)
                top = (solid & (labels != ClassId.CEILING)).any(axis=2)
                g = arrays["scene_grid_to_world"]  # grid frame in metres, rotation identity
                x0, y0 = g[0, 3], g[1, 3]
                extent = (x0, x0 + top.shape[0] * VOXEL_SIZE, y0, y0 + top.shape[1] * VOXEL_SIZE)
                ax.imshow(top.T, origin="lower", extent=extent, cmap="Greys", alpha=0.5)
                first = False
            xy = arrays["cam_to_world"][:, :2, 3]
            ax.plot(xy[:, 0], xy[:, 1], "-o", ms=2, label=name)
        ax.set_title(f"sequence {s} (scene {int(arrays['scene_index'].reshape(-1)[0])})")
        ax.set_aspect("equal")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("data", nargs="+", metavar="NAME=PATH", help="a built data set folder and its label")
    p.add_argument("--max-sequences", type=int, default=None, help="the first N sequences of each")
    p.add_argument("--per-sequence", action="store_true", help="print every sequence's row too")
    p.add_argument("--png", default=None, help="draw the walks of the first (up to 4) sequences here")
    args = p.parse_args()
    data: dict[str, Path] = {}
    for item in args.data:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            p.error(f"expected NAME=PATH, got {item!r}")
        data[name] = Path(path)
    print("| data set | sequences | path (m) | kept positions | observed voxels | occupied voxels seen |")
    print("| --- | --: | --: | --: | --: | --: |")
    rows = []
    for name, root in data.items():
        figures = []
        for s, shard in _sequences(root, args.max_sequences):
            f = walk_figures(read_sequence(shard, s, KEYS))
            figures.append(f)
            if args.per_sequence:
                rows.append((f"{name} #{s}", 1, f))
        mean = {k: float(np.mean([f[k] for f in figures])) for k in figures[0]}
        rows.append((name, len(figures), mean))
    for name, count, f in rows:
        print(
            f"| {name} | {count} | {f['path_m']:.2f} | {f['positions']:.1f} | {f['observed_voxels']:.0f} "
            f"| {100 * f['occupied_seen']:.1f} % |"
        )
    if args.png:
        common = sorted(
            set.intersection(*({s for s, _ in _sequences(r, args.max_sequences)} for r in data.values()))
        )
        _draw(Path(args.png), data, common[:4])


if __name__ == "__main__":
    main()
