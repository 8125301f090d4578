"""The Markdown / JSON writer and the end-to-end ``evaluate`` on a tiny set."""

from __future__ import annotations

import json

import pytest

from gpocc_env.core.classes import CLASS_NAMES
from perception.evaluation import OccupancyEvalConfig, evaluate
from perception.evaluation.methods import load_model
from perception.evaluation.report import class_table, component_table, profile_table, sampling_pruning_table
from perception.evaluation.run import pruning_ablation


def _summary(iou, miou, fps=10.0):
    per = {c: float(i) for i, c in enumerate(CLASS_NAMES[1:])}
    per["tvs"] = float("nan")
    return {"iou": iou, "miou": miou, "per_class": per, "fps": fps}


def test_class_table_layout():
    md = class_table("T", {"A": _summary(53.554, 45.1)})
    header, rule, row = md.strip().splitlines()[2:]
    assert header.split("|")[1:-1] == [f" {h} " for h in ["Method", "IoU", *CLASS_NAMES[1:], "mIoU"]]
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert len(cells) == 14 and rule.count("|") == 15
    assert cells[:3] == ["A", "53.55", "0.00"] and cells[-1] == "45.10"
    assert cells[1 + CLASS_NAMES.index("tvs")] == "-"  # NaN class


def test_small_tables():
    rows = {"GPOcc": _summary(60.0, 50.0, 12.345), "GPOcc++": _summary(61.0, 52.0)}
    assert "| GPOcc | 50.00 | 60.00 |" in sampling_pruning_table("t", rows)
    assert "| GPOcc++ | 61.00 | 52.00 | - | - |" in component_table("t", rows, {})
    assert "| GPOcc | 60.00 | 50.00 | 12.35 | 1.50M |" in profile_table("t", rows, {"GPOcc": 1_500_000})


def test_evaluate_writes_tables_and_json(eval_data, tiny_checkpoints, tmp_path):
    config = OccupancyEvalConfig(
        data_dir=str(eval_data),
        out_dir=str(tmp_path),
        checkpoints=(("gpocc", tiny_checkpoints["gpocc"]), ("gpocc_pp", tiny_checkpoints["gpocc_pp"])),
        frame_stride=3,
        carving_of="gpocc_pp",
        embodied_occupancy_threshold=0.6,
        progress=False,
    )
    results = evaluate(config)
    assert results["meta"]["embodied decision rule"] == "occupied when 1 - p_empty > 0.6"
    names = {
        "Oracle mapper (upper bound)",
        "GPOcc",
        "GPOcc++",
        "GPOcc++ + free-space carving",
        "w/o opacity pruning",
        "Depth back-projection",
    }
    assert set(results["monocular"]) == names and set(results["embodied"]) == names
    # no memory in the monocular protocol: the carving row repeats its model's
    mono = results["monocular"]
    assert mono["GPOcc++ + free-space carving"]["iou"] == mono["GPOcc++"]["iou"]
    loaded = json.loads((tmp_path / "results.json").read_text())
    assert loaded["monocular"]["GPOcc"]["iou"] == pytest.approx(results["monocular"]["GPOcc"]["iou"])
    md = (tmp_path / "results.md").read_text()
    for title in (
        "Table 1 layout",
        "Table 2 layout",
        "Table 4 layout",
        "Table 5 layout",
        "Profile, monocular",
    ):
        assert title in md


def test_each_checkpoints_calibrated_rule_is_the_default_and_an_unpruned_one_is_ablated_with_pruning(
    eval_data, tiny_checkpoints, tmp_path
):
    def run(rule, out):
        config = OccupancyEvalConfig(
            data_dir=str(eval_data),
            out_dir=str(tmp_path / out),
            checkpoints=(("gpocc", tiny_checkpoints["calibrated"]),),
            main="gpocc",
            baselines=False,
            frame_stride=6,
            embodied_occupancy_threshold=rule,
            progress=False,
        )
        return evaluate(config)

    def scores(results, name):  # what the confusion matrix gives (not the timing)
        return {k: v for k, v in results["embodied"][name].items() if k != "fps"}

    default, explicit, argmax = run("checkpoint", "a"), run(0.6, "b"), run("argmax", "c")
    assert default["meta"]["embodied decision rule"] == "occupied when 1 - p_empty > 0.6"
    assert argmax["meta"]["embodied decision rule"] == "argmax (paper)"
    assert scores(default, "GPOcc") == scores(explicit, "GPOcc")
    assert scores(default, "GPOcc") != scores(argmax, "GPOcc")
    assert set(default["embodied"]) == {"GPOcc", "with opacity pruning (tau = 0.01)"}
    assert default["ablation_sampling_pruning"][1] == "with opacity pruning (tau = 0.01)"


def test_the_pruning_ablation_of_a_rule_that_merges_anchors_pairs_two_rows_with_all_anchors(
    eval_data, tiny_checkpoints, tmp_path
):
    config = OccupancyEvalConfig(
        data_dir=str(eval_data),
        out_dir=str(tmp_path / "merged"),
        checkpoints=(("gpocc_pp", tiny_checkpoints["merged"]),),
        pruning_ablation_of="gpocc_pp",
        baselines=False,
        frame_stride=6,
        progress=False,
    )
    results = evaluate(config)
    pruned, all_k = "with opacity pruning (tau = 0.01)", "GPOcc++ (all K anchors)"
    assert set(results["embodied"]) == {"GPOcc++", pruned, all_k}
    assert results["ablation_sampling_pruning"][1:3] == [pruned, all_k]
    # the untrained head's opacities are ~0.5, so pruning at 0.01 removes nothing: the pair differs
    # in the pruning alone, and here it scores the same
    assert load_model(tiny_checkpoints["merged"]).config.prune_tau == 0.0
    for protocol in ("embodied", "monocular"):
        a = {k: v for k, v in results[protocol][pruned].items() if k != "fps"}
        b = {k: v for k, v in results[protocol][all_k].items() if k != "fps"}
        assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # NaN: a class never seen
    assert results["embodied"][all_k]["tp"] + results["embodied"][all_k]["fp"] > 0  # not two empty maps
    assert results["embodied_rules"][pruned] == results["embodied_rules"][all_k] == 0.05


def test_the_pruning_ablation_takes_the_other_setting(tiny_checkpoints):
    pruned, unpruned = load_model(tiny_checkpoints["gpocc"]), load_model(tiny_checkpoints["calibrated"])
    assert pruned.config.prune_tau > 0 and unpruned.config.prune_tau == 0
    assert pruning_ablation(pruned) == ("w/o opacity pruning", 0.0)
    assert pruning_ablation(unpruned) == ("with opacity pruning (tau = 0.01)", 0.01)


def test_eval_config_checks(tiny_checkpoints, tmp_path):
    with pytest.raises(ValueError, match="carving_of"):
        OccupancyEvalConfig(
            data_dir=".",
            out_dir=".",
            checkpoints=(("gpocc", tiny_checkpoints["gpocc"]),),
            main="gpocc",
            carving_of="gpocc_pp",
        )
    with pytest.raises(ValueError, match="embodied_occupancy_threshold"):
        OccupancyEvalConfig(
            data_dir=".",
            out_dir=".",
            checkpoints=(("gpocc", tiny_checkpoints["gpocc"]),),
            main="gpocc",
            embodied_occupancy_threshold=1.0,
        )
    with pytest.raises(ValueError, match="embodied_occupancy_threshold must be one of"):
        OccupancyEvalConfig(
            data_dir=".",
            out_dir=".",
            checkpoints=(("gpocc", tiny_checkpoints["gpocc"]),),
            main="gpocc",
            embodied_occupancy_threshold="calibrated",
        )
    with pytest.raises(ValueError, match="unknown roles"):
        OccupancyEvalConfig(data_dir=".", out_dir=".", checkpoints=(("nope", tiny_checkpoints["gpocc"]),))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        OccupancyEvalConfig(
            data_dir=".",
            out_dir=".",
            checkpoints=(("gpocc_pp", str(tmp_path / "x.pt")),),
            pruning_ablation_of=None,
        )


def test_merge_results_unions_methods_and_checks_settings():
    from perception.evaluation.report import merge_results

    def part(name, stride=1, tau=None, ablation=(), rule=None):
        cfg = {"data_dir": "d", "frame_stride": stride, "max_sequences": None}
        if tau is not None:  # reports written before the threshold existed lack the key
            cfg["embodied_occupancy_threshold"] = tau
        meta = {"checkpoints": name, "evaluation time (s)": 1.0}
        if rule is not None:
            meta["embodied decision rule"] = rule
        s = _summary(1.0, 2.0)
        return {
            "monocular": {name: s},
            "embodied": {name: s},
            "params": {name: 1},
            "config": cfg,
            "meta": meta,
            "ablation_sampling_pruning": list(ablation),
            "ablation_components": [],
        }

    merged = merge_results([part("A"), part("B")])
    assert set(merged["monocular"]) == {"A", "B"} and set(merged["params"]) == {"A", "B"}
    with pytest.raises(ValueError, match="differ"):
        merge_results([part("A"), part("B", stride=2)])
    with pytest.raises(ValueError, match="differ"):
        merge_results([part("A"), part("B", tau=0.9)])
    assert set(merge_results([part("A", tau=0.9), part("B", tau=0.9)])["embodied"]) == {"A", "B"}
    # a part that ran the pruning ablation lists it; the merged report keeps it, in its place
    merged = merge_results(
        [part("A", ablation=("K1", "G"), rule="r1"), part("B", ablation=("K1", "P", "G"), rule="r2")]
    )
    assert merged["ablation_sampling_pruning"] == ["K1", "P", "G"]
    assert merged["meta"]["embodied decision rule"] == "r1; r2"  # reports without per-row rules
    a, b = part("A"), part("B")
    a["embodied_rules"], b["embodied_rules"] = {"A": 0.9995}, {"B": 0.9}
    assert merge_results([a, b])["meta"]["embodied decision rule"] == (
        "each checkpoint's calibrated rule: A: occupied when 1 - p_empty > 0.9995; B: occupied when 1 - p_empty > 0.9"
    )
    b["embodied_rules"] = {"B": 0.9995}
    assert merge_results([a, b])["meta"]["embodied decision rule"] == "occupied when 1 - p_empty > 0.9995"
