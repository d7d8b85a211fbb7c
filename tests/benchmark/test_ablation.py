from collections import Counter

import numpy as np

from benchmark import ablation, runner
from benchmark.budget import get_budget
from benchmark.registry import get_task


def test_shuffle_permutes_drawings_within_each_class(synthetic_data):
    test = get_task("conformity").pairs(synthetic_data, "test")
    sh = ablation.shuffled_drawings(test)
    a, b = test.frame, sh.frame
    for col in ("pair_id", "state_id", "label", "negative_kind", "hard", "class"):
        assert (a[col].to_numpy() == b[col].to_numpy()).all(), col
    for cls in a["class"].unique():
        m = (a["class"] == cls).to_numpy()
        assert Counter(a["view_id"][m]) == Counter(b["view_id"][m])
    assert (a["view_id"].to_numpy() != b["view_id"].to_numpy()).mean() > 0.5
    # a drawing moves with its furniture id
    pairs_of = set(zip(a["view_id"], a["furniture_id"], strict=True))
    assert set(zip(b["view_id"], b["furniture_id"], strict=True)) <= pairs_of
    again = ablation.shuffled_drawings(test).frame
    assert (again["view_id"].to_numpy() == b["view_id"].to_numpy()).all()


def test_runner_ablates_trained_baselines_only(synthetic_data, tmp_path):
    smoke = get_budget("smoke")
    rec = runner.run_one(synthetic_data, "conformity", "bias-probe", 0, smoke, "cpu",
                         results_dir=tmp_path)
    assert set(rec["per_source"]) == {"ikea"}  # the synthetic furniture are not procedural
    entry = rec["ablation"]["shuffled_drawing"]
    # bias-probe never reads the drawing: shuffling it changes nothing
    assert entry["auroc"]["value"] == rec["metrics"]["auroc"]["value"]
    assert entry["drop"] == 0.0 and set(entry["per_class"]) == set(rec["per_class"])
    assert "ablation_s" in rec["timings"] and "ablation_s" not in runner.DURATIONS
    assert np.isclose(rec["timings"]["total_s"], sum(rec["timings"][k] for k in runner.DURATIONS),
                      atol=1e-3)
    plain = runner.run_one(synthetic_data, "conformity", "random", 0, smoke, "cpu",
                           results_dir=None)
    assert "ablation" not in plain
