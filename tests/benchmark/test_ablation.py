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
    # beside it, what a perfect reader of the drawing would lose on the same shuffle
    bound = entry["perfect_reader"]
    assert 0.0 <= bound["drop"] <= 0.5 and np.isclose(bound["auroc"] + bound["drop"], 1.0)
    assert "ablation_s" in rec["timings"] and "ablation_s" not in runner.DURATIONS
    assert np.isclose(rec["timings"]["total_s"], sum(rec["timings"][k] for k in runner.DURATIONS),
                      atol=1e-3)
    plain = runner.run_one(synthetic_data, "conformity", "random", 0, smoke, "cpu",
                           results_dir=None)
    assert "ablation" not in plain


def _pairs(rows):
    import pandas as pd

    from benchmark.data import PairSet

    cols = ["pair_id", "furniture_id", "view_id", "class", "state_furniture_id", "label"]
    frame = pd.DataFrame(rows, columns=cols)
    frame["negative_kind"], frame["hard"] = "", False
    return PairSet(None, frame, task="conformity", split="test")


def test_perfect_reader_cannot_drop_where_a_class_has_one_furniture():
    # two furniture, one class each: the shuffle can only trade views of one furniture
    rows = [(f"{i}", fid, f"{fid}-v{i % 3}", cls, fid, i % 2)
            for i, (fid, cls) in enumerate([("a", "chair"), ("b", "table")] * 6)]
    test = _pairs(rows)
    bound = ablation.reader_bound(test, ablation.shuffled_drawings(test))
    assert bound["auroc"] == 1.0 and bound["drop"] == 0.0


def test_perfect_reader_drop_is_the_share_of_positives_that_lost_their_drawing():
    # one class, two furniture: positives whose drawing went to the other lose it
    rows = [(f"{i}", fid, f"{fid}-v{i}", "table", fid, int(i % 3 == 0))
            for i, fid in enumerate(["a", "b"] * 9)]
    test = _pairs(rows)
    sh = ablation.shuffled_drawings(test)
    a, b = test.frame, sh.frame
    pos = (a["label"] == 1).to_numpy()
    kept = (b["furniture_id"].to_numpy() == a["state_furniture_id"].to_numpy())[pos].mean()
    assert 0.0 < kept < 1.0  # the fixture exercises both cases
    bound = ablation.reader_bound(test, sh)
    assert np.isclose(bound["auroc"], 0.5 + 0.5 * kept, atol=1e-6)
    assert np.isclose(bound["drop"], 0.5 * (1 - kept), atol=1e-6)
    only_positives = _pairs([r for r in rows if r[5] == 1])
    assert ablation.reader_bound(only_positives, only_positives) is None

