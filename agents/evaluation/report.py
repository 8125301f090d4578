"""Reports of an evaluation: Markdown tables (a summary row per agent, then each agent's episodes) and
a plot of coverage (m^2, ratio) and IoU against steps with one mean curve (and a +/- std band) per agent.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from agents.evaluation.runner import EpisodeRecord, EvalResults
from gpocc_env.core.files import atomic_path, atomic_write_text


def _mean_std(values: list[float]) -> str:
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=np.float64)
    if v.size == 0:
        return "n/a"
    return f"{v.mean():.3f} ± {v.std():.3f}"


def _at(curve: list[float], step: int) -> float:
    return curve[min(step, len(curve) - 1)]


def summary_rows(results: EvalResults) -> list[dict[str, str]]:
    """One row per agent: coverage at 1/5, 1/2 and the end of the episode, its mean over steps, collisions, IoU, mIoU, scene IoU, steps/s."""
    steps = results.config.steps
    marks = sorted({max(1, steps // 5), max(1, steps // 2)})
    rows = []
    for agent in results.agents:
        recs = results.by_agent(agent)
        row = {"agent": agent, "episodes": str(len(recs))}
        for m in marks:
            row[f"area m² @{m}"] = _mean_std([_at(r.area_m2, m) for r in recs])
        row[f"area m² @{steps}"] = _mean_std([r.area_m2[-1] for r in recs])
        row[f"ratio @{steps}"] = _mean_std([r.ratio[-1] for r in recs])
        row["mean ratio over steps"] = _mean_std([float(np.mean(r.ratio)) for r in recs])
        row["collisions"] = _mean_std([float(r.collisions) for r in recs])
        row["IoU"] = _mean_std([r.final_iou for r in recs])
        row["mIoU"] = _mean_std([r.final_miou for r in recs])
        row["scene IoU"] = _mean_std([r.final_scene_iou for r in recs])
        row["steps/s"] = _mean_std([_steps_per_s(r) for r in recs])
        rows.append(row)
    return rows


def paired_rows(results: EvalResults, reference: str) -> list[dict[str, str]]:
    """Each other agent against ``reference``, episode by episode (same scene, start and seed).

    The mean ± std of the per-episode differences (agent - reference) of the final explored ratio,
    collisions, IoU, mIoU and scene IoU, and on how many episodes the agent's IoU is the higher.
    Paired differences cancel what the episodes share (the scene's difficulty), so their spread is
    the one to hold a difference against.

    Raises:
        ValueError: ``reference`` is not an agent of ``results``, or an agent lacks one of its episodes.
    """
    if reference not in results.agents:
        raise ValueError(f"paired_against={reference!r} is not an agent of this evaluation: {results.agents}")
    base = {(r.episode, r.scene, r.seed): r for r in results.by_agent(reference)}
    rows = []
    for agent in results.agents:
        if agent == reference:
            continue
        pairs = [(r, base.get((r.episode, r.scene, r.seed))) for r in results.by_agent(agent)]
        if any(b is None for _, b in pairs) or len(pairs) != len(base):
            raise ValueError(
                f"paired_against={reference!r}: {agent} and {reference} did not run the same episodes"
            )
        diff = {
            "ratio": [r.ratio[-1] - b.ratio[-1] for r, b in pairs],
            "collisions": [float(r.collisions - b.collisions) for r, b in pairs],
            "IoU": [r.final_iou - b.final_iou for r, b in pairs],
            "mIoU": [r.final_miou - b.final_miou for r, b in pairs],
            "scene IoU": [r.final_scene_iou - b.final_scene_iou for r, b in pairs],
        }
        row = {"agent": agent, "episodes": str(len(pairs))}
        row.update({f"Δ {key}": _mean_std(values) for key, values in diff.items()})
        row["IoU higher in"] = f"{sum(d > 0 for d in diff['IoU'])} / {len(pairs)}"
        rows.append(row)
    return rows


def _steps_per_s(r: EpisodeRecord) -> float:
    """Env steps per second of the episode (its wall time includes the reset and any video frames)."""
    return (len(r.ratio) - 1) / r.seconds if r.seconds > 0 else float("nan")


def _table(rows: list[dict[str, str]]) -> str:
    if not rows:
        return ""
    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    lines += ["| " + " | ".join(row[h] for h in head) + " |" for row in rows]
    return "\n".join(lines)


def markdown_report(
    results: EvalResults, title: str = "Scripted-walk evaluation", paired_against: str | None = None
) -> str:
    """The summary table, the paired differences against ``paired_against`` (if given), then one
    table of episodes per agent (mean ± std over episodes)."""
    c = results.config
    out = [
        f"## {title}",
        "",
        f"Split `{c.split}` (scenes {c.first_scene}..{c.first_scene + c.scenes - 1}), {c.episodes} episode(s) of "
        f"{c.steps} steps per agent, mapper `{c.mapper}`, {c.image_size} px images, seed {c.seed}. "
        "Coverage = explored navigable floor (Active Neural SLAM); IoU / mIoU of the mapper on the observed "
        "voxels at the end of the episode (embodied protocol); scene IoU: its binary IoU on the whole scene "
        "grid, unobserved occupied voxels counted as missed (rewards seeing more and mapping it well). "
        "Mean ± std over episodes.",
        "",
        _table(summary_rows(results)),
    ]
    if paired_against is not None:
        out += [
            "",
            f"### Against {paired_against}, episode by episode",
            "",
            "Mean ± std over episodes of each agent's final figure minus the reference's on the same "
            "episode (scene, start, seed).",
            "",
            _table(paired_rows(results, paired_against)),
        ]
    for agent in results.agents:
        rows = [
            {
                "episode": str(r.episode),
                "scene": r.scene,
                "seed": str(r.seed),
                "area m²": f"{r.area_m2[-1]:.2f}",
                "ratio": f"{r.ratio[-1]:.3f}",
                "collisions": str(r.collisions),
                "IoU": f"{r.final_iou:.3f}",
                "mIoU": f"{r.final_miou:.3f}",
                "scene IoU": f"{r.final_scene_iou:.3f}",
                "seconds": f"{r.seconds:.0f}",
                "steps/s": f"{_steps_per_s(r):.1f}",
            }
            for r in results.by_agent(agent)
        ]
        out += ["", f"### {agent}", "", _table(rows)]
    return "\n".join(out) + "\n"


def plot_curves(results: EvalResults, path: str | Path) -> Path:
    """Coverage m², coverage ratio, IoU and scene IoU against steps, mean curves (±std bands for coverage)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    has_iou = any(r.iou for r in results.records)
    # The scene IoU panel needs every sample of it (results saved before it was recorded have none).
    has_scene = has_iou and all(len(r.scene_iou) == len(r.iou) for r in results.records if r.iou)
    panels = 2 + has_iou + has_scene
    fig, axes = plt.subplots(1, panels, figsize=(5 * panels, 4))
    for agent in results.agents:
        for ax, key, label in (
            (axes[0], "area_m2", "explored area (m²)"),
            (axes[1], "ratio", "explored ratio"),
        ):
            curve = results.curve(agent, key)
            mean, std = curve.mean(axis=0), curve.std(axis=0)
            steps = np.arange(curve.shape[1])
            ax.plot(steps, mean, label=agent)
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
            ax.set_xlabel("step")
            ax.set_ylabel(label)
        if has_iou:
            recs = [r for r in results.by_agent(agent) if r.iou]
            n = min(len(r.iou) for r in recs)
            metric_steps = recs[0].metric_steps[:n]
            series = [("iou", "IoU (observed voxels)")]
            if has_scene:
                series.append(("scene_iou", "scene IoU (whole grid)"))
            for ax, (key, label) in zip(axes[2:], series, strict=True):
                values = np.array([getattr(r, key)[:n] for r in recs])
                ax.plot(metric_steps, values.mean(axis=0), marker="o", label=agent)
                ax.set_xlabel("step")
                ax.set_ylabel(label)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    c = results.config
    fig.suptitle(f"{c.split} split, mapper {c.mapper}, {c.episodes} episode(s) per agent")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def write_outputs(
    results: EvalResults, output_dir: str | Path | None = None, paired_against: str | None = None
) -> dict[str, Path]:
    """``report.md`` (with the paired table against ``paired_against``, if given), ``coverage.png``
    and ``results.json`` in ``output_dir`` (default the config's)."""
    report = markdown_report(results, paired_against=paired_against)  # its errors come before any write
    out = Path(output_dir or results.config.output_dir or "outputs/eval")
    out.mkdir(parents=True, exist_ok=True)
    paths = {"report": out / "report.md", "plot": out / "coverage.png", "json": out / "results.json"}
    atomic_write_text(paths["report"], report)
    plot_curves(results, paths["plot"])
    results.save_json(paths["json"])
    return paths
