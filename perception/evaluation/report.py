"""Markdown tables in the layout of the paper's Tables 1 / 2, 4, 5 and its profile tables, plus JSON.

Every figure is a percentage (IoU, per-class IoU, mIoU) or frames per second, with two decimals
as in the paper; a class absent from both the ground truth and the predictions shows "-".
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from gpocc_env.core.classes import CLASS_NAMES
from gpocc_env.core.files import atomic_write_text

SEMANTIC_CLASSES: tuple[str, ...] = tuple(CLASS_NAMES[1:])


def _f(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"


def class_table(title: str, rows: dict[str, dict[str, Any]]) -> str:
    """Tables 1 / 2 layout: ``Method | IoU | ceiling .. objects | mIoU``."""
    head = ["Method", "IoU", *SEMANTIC_CLASSES, "mIoU"]
    lines = [
        f"**{title}**",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] + [":-:"] * (len(head) - 1)) + "|",
    ]
    for name, s in rows.items():
        cells = [name, _f(s["iou"]), *(_f(s["per_class"][c]) for c in SEMANTIC_CLASSES), _f(s["miou"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def sampling_pruning_table(title: str, rows: dict[str, dict[str, Any]]) -> str:
    """Table 4 layout: ``Setting | mIoU | IoU``."""
    lines = [f"**{title}**", "", "| Setting | mIoU | IoU |", "|---|:-:|:-:|"]
    lines += [f"| {name} | {_f(s['miou'])} | {_f(s['iou'])} |" for name, s in rows.items()]
    return "\n".join(lines) + "\n"


def component_table(title: str, mono: dict[str, dict[str, Any]], emb: dict[str, dict[str, Any]]) -> str:
    """Table 5 layout: ``Setting | Monocular IoU | mIoU | Embodied IoU | mIoU``."""
    lines = [
        f"**{title}**",
        "",
        "| Setting | Monocular IoU | Monocular mIoU | Embodied IoU | Embodied mIoU |",
        "|---|:-:|:-:|:-:|:-:|",
    ]
    for name in mono:
        m, e = mono[name], emb.get(name)
        ei, em = (e["iou"], e["miou"]) if e else (None, None)
        lines.append(f"| {name} | {_f(m['iou'])} | {_f(m['miou'])} | {_f(ei)} | {_f(em)} |")
    return "\n".join(lines) + "\n"


def profile_table(title: str, rows: dict[str, dict[str, Any]], params: dict[str, int | None]) -> str:
    """Profile tables layout: ``Model | IoU | mIoU | FPS | #Params``."""
    lines = [f"**{title}**", "", "| Model | IoU | mIoU | FPS | #Params |", "|---|:-:|:-:|:-:|:-:|"]
    for name, s in rows.items():
        p = params.get(name)
        ps = "-" if p is None else f"{p / 1e6:.2f}M"
        lines.append(f"| {name} | {_f(s['iou'])} | {_f(s['miou'])} | {_f(s['fps'])} | {ps} |")
    return "\n".join(lines) + "\n"


def write_report(results: dict[str, Any], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``results.json`` and ``results.md`` (all tables) under ``out_dir``; returns both paths.

    ``results``: ``{"monocular": {name: summary}, "embodied": {name: summary}, "params": {name: int},
    "ablation_sampling_pruning": [names], "ablation_components": [names], "meta": {...}}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mono, emb, params = results["monocular"], results["embodied"], results["params"]
    meta = results.get("meta", {})
    parts = [
        "# Occupancy evaluation\n",
        "".join(f"- {k}: {v}\n" for k, v in meta.items()),
        class_table("Monocular prediction (Occ-ScanNet protocol, Table 1 layout)", mono),
        class_table("Embodied prediction (EmbodiedOcc-ScanNet protocol, Table 2 layout)", emb),
    ]
    sp = [n for n in results.get("ablation_sampling_pruning", []) if n in mono]
    if sp:
        parts.append(
            sampling_pruning_table(
                "Volumetric ray sampling and opacity pruning (Table 4 layout, monocular)",
                {n: mono[n] for n in sp},
            )
        )
    comp = [n for n in results.get("ablation_components", []) if n in mono]
    if comp:
        parts.append(component_table("GPOcc++ components (Table 5 layout)", {n: mono[n] for n in comp}, emb))
    parts.append(profile_table("Profile, monocular (CPU)", mono, params))
    parts.append(profile_table("Profile, embodied (CPU; FPS of the streaming update)", emb, params))
    md = out / "results.md"
    atomic_write_text(md, "\n".join(parts))
    js = out / "results.json"
    atomic_write_text(js, json.dumps(results, indent=1, sort_keys=True, default=float))
    return js, md


def describe_rules(rules: dict[str, float | None]) -> str:
    """The report's "embodied decision rule" line from each learned row's threshold (None = argmax)."""

    def one(tau: float | None) -> str:
        return "argmax (paper)" if tau is None else f"occupied when 1 - p_empty > {tau}"

    taus = set(rules.values())
    if len(taus) <= 1:
        return one(next(iter(taus), None))
    return "each checkpoint's calibrated rule: " + "; ".join(f"{n}: {one(t)}" for n, t in rules.items())


def _protocol_settings(part: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    settings = {k: part["config"].get(k) for k in keys}  # .get: reports older than the threshold
    if settings["embodied_occupancy_threshold"] is None:  # its value before "checkpoint" existed
        settings["embodied_occupancy_threshold"] = "argmax"
    return settings


def merge_results(parts: list[dict[str, Any]], order: list[str] | None = None) -> dict[str, Any]:
    """Union of the methods of several ``evaluate`` results on the same data (e.g. run in parallel processes).

    ``order``: row names in table order (rows not listed follow, in the order met).

    Raises:
        ValueError: the parts were scored on different data, strides, sequence counts or embodied
            decision rules.
    """
    if not parts:
        raise ValueError("merge_results: nothing to merge")
    keys = ("data_dir", "frame_stride", "max_sequences", "embodied_occupancy_threshold")
    first = _protocol_settings(parts[0], keys)
    for p in parts[1:]:
        other = _protocol_settings(p, keys)
        if other != first:
            raise ValueError(
                f"merge_results: parts differ in their data / protocol settings: {first} vs {other}"
            )
    merged = {k: {} for k in ("monocular", "embodied", "params")}
    for p in parts:
        for k in merged:
            merged[k].update(p[k])
    if order is not None:
        for k in ("monocular", "embodied"):
            rows = merged[k]
            names = [n for n in order if n in rows] + [n for n in rows if n not in order]
            merged[k] = {n: rows[n] for n in names}
    for key in ("ablation_sampling_pruning", "ablation_components"):
        # each part lists the rows it ran; the longest list gives the order, the others add theirs
        lists = sorted((p[key] for p in parts), key=len, reverse=True)
        merged[key] = list(dict.fromkeys(n for names in lists for n in names))
    meta = dict(parts[0]["meta"])
    meta["checkpoints"] = "; ".join(p["meta"]["checkpoints"] for p in parts)
    if all("embodied_rules" in p for p in parts):
        merged["embodied_rules"] = {n: t for p in parts for n, t in p["embodied_rules"].items()}
        meta["embodied decision rule"] = describe_rules(merged["embodied_rules"])
    else:  # reports older than the per-row rules
        rules = [r for r in dict.fromkeys(p["meta"].get("embodied decision rule") for p in parts) if r]
        if rules:
            meta["embodied decision rule"] = "; ".join(rules)
    meta["evaluation time (s)"] = (
        " + ".join(str(p["meta"]["evaluation time (s)"]) for p in parts) + " (parallel processes)"
    )
    merged["meta"] = meta
    merged["config"] = [p["config"] for p in parts]
    return merged
