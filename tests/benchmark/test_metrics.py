import numpy as np
import pandas as pd
import pytest
from sklearn import metrics as skm

from benchmark import metrics
from builder.geometry import rng_for

# Hand-computed example (threshold 0.5):
#   positives 0.9 0.7 0.3 0.8 ; negatives 0.6 0.2 0.4 0.55 0.1
#   predicted positive: 0.9 0.7 0.8 | 0.6 0.55  -> TP 3, FN 1, FP 2, TN 3
#   accuracy 6/9; balanced (3/4 + 3/5)/2 = 0.675; F1 2*3/(2*3+2+1) = 6/9
#   AUROC: 0.9, 0.7, 0.8 beat all 5 negatives, 0.3 beats 2 -> 17/20
#   AP: ranked P P P N N N P N N -> (1 + 1 + 1 + 4/7)/4 = 25/28
Y = np.array([1, 1, 1, 0, 0, 0, 0, 1, 0])
S = np.array([0.9, 0.7, 0.3, 0.6, 0.2, 0.4, 0.55, 0.8, 0.1])
HAND = {"accuracy": 6 / 9, "balanced_accuracy": 0.675, "f1": 6 / 9, "auroc": 17 / 20,
        "average_precision": 25 / 28}


def test_hand_computed_example():
    got = metrics.point_metrics(Y, S)
    assert got == pytest.approx(HAND, abs=1e-12)
    assert metrics.confusion(Y, S) == [[3, 2], [1, 3]]
    reps = metrics.replicate_metrics(Y, S, np.ones((1, len(Y))))
    assert {k: v[0] for k, v in reps.items()} == pytest.approx(HAND, abs=1e-12)
    summary = metrics.summarize(Y, S, np.zeros(len(Y)), n_resamples=50, rng=rng_for("t"))
    assert {k: summary[k]["value"] for k in metrics.METRICS} == pytest.approx(HAND, abs=1e-12)
    assert summary["confusion_matrix"] == [[3, 2], [1, 3]]
    assert (summary["n"], summary["n_positive"], summary["n_negative"]) == (9, 4, 5)


def test_threshold_is_inclusive():
    assert metrics.point_metrics([1, 0], [0.5, 0.49])["accuracy"] == 1.0


def test_replicates_match_sklearn_weighted():
    rng = np.random.default_rng(3)
    n = 400
    y = rng.integers(0, 2, n)
    s = np.round(rng.random(n), 2)  # many ties
    s[:50] = 0.5  # ties at the threshold
    w = metrics.cluster_bootstrap_weights(rng.integers(0, 4, n), 12, rng)
    reps = metrics.replicate_metrics(y, s, w)
    for b in range(len(w)):
        ref = metrics.point_metrics(y, s, sample_weight=w[b])
        for k in metrics.METRICS:
            assert reps[k][b] == pytest.approx(ref[k], rel=1e-10, abs=1e-12), (k, b)
    ref_auc = skm.roc_auc_score(y, s, sample_weight=w[0])
    assert reps["auroc"][0] == pytest.approx(ref_auc, rel=1e-10)


def test_cluster_bootstrap_structure():
    groups = np.array(["a"] * 5 + ["b"] * 3 + ["c"] * 7)
    w = metrics.cluster_bootstrap_weights(groups, 300, rng_for("structure"))
    sizes = {"a": 5, "b": 3, "c": 7}
    whole_clusters_absent = 0
    for row in w:
        for g, n in sizes.items():
            total = row[groups == g].sum()
            assert total % n == 0  # each drawn copy draws n_g pairs
            whole_clusters_absent += total == 0
    assert whole_clusters_absent > 0  # furniture are resampled, not only pairs
    again = metrics.cluster_bootstrap_weights(groups, 300, rng_for("structure"))
    assert np.array_equal(w, again)
    order = np.arange(len(groups))[::-1]
    permuted = metrics.cluster_bootstrap_weights(groups, 300, rng_for("structure"), order)
    assert np.array_equal(permuted[:, np.argsort(order)], w)


def test_summarize_interval_and_degenerate():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 300)
    s = np.clip(y * 0.3 + rng.random(300) * 0.7, 0, 1)
    g = rng.integers(0, 5, 300)
    a = metrics.summarize(y, s, g, n_resamples=200, rng=rng_for("x"))
    b = metrics.summarize(y, s, g, n_resamples=200, rng=rng_for("x"))
    assert a == b
    for k in metrics.METRICS:
        lo, hi = a[k]["ci95"]
        assert lo <= a[k]["value"] <= hi and lo < hi
    one = metrics.summarize(np.ones(5), np.ones(5), np.zeros(5), n_resamples=20, rng=rng_for("y"))
    assert one["auroc"] == {"value": None, "ci95": None}


def _frame():
    rows = []
    for f, cls in (("f1", "chair"), ("f2", "chair"), ("f3", "table")):
        for kind, n in (("positive", 6), ("incomplete", 3), ("misassembled", 3)):
            for i in range(n):
                rows.append({"pair_id": f"{f}-{kind}-{i}", "furniture_id": f, "class": cls,
                             "label": int(kind == "positive"), "negative_kind": kind,
                             "hard": kind == "misassembled"})
    rows.append({"pair_id": "f3-other", "furniture_id": "f3", "class": "table", "label": 0,
                 "negative_kind": "other_furniture", "hard": True})
    return pd.DataFrame(rows)


def test_report_breakdowns():
    f = _frame()
    s = np.where(f["label"] == 1, 0.8, 0.3)
    s[(f["negative_kind"] == "misassembled").to_numpy()] = 0.9
    rep = metrics.report(f, s, task="t", split="test", n_resamples=30)
    assert set(rep["per_class"]) == {"chair", "table"}
    assert rep["per_class"]["table"]["n"] == 13
    assert rep["per_kind"]["incomplete"]["auroc"]["value"] == 1.0
    assert rep["per_kind"]["misassembled"]["auroc"]["value"] == 0.0
    # positives vs that kind, among the furniture that have such negatives (f3 only)
    assert rep["per_kind"]["other_furniture"]["n"] == 7
    assert rep["per_kind"]["other_furniture"]["n_furniture"] == 1
    # hard tier flags no positive: all positives join it
    assert rep["hard"]["metrics"]["n"] == 18 + 9 + 1
    assert rep["hard"]["metrics"]["auroc"]["value"] == pytest.approx(1 / 10)
    assert rep["curves"]["roc"]["fpr"][0] == 0.0 and rep["curves"]["roc"]["tpr"][-1] == 1.0


def test_aggregate():
    assert metrics.aggregate([0.5, 0.7, None]) == {
        "mean": pytest.approx(0.6), "std": pytest.approx(np.std([0.5, 0.7], ddof=1)), "n": 2}
    assert metrics.aggregate([0.5]) == {"mean": 0.5, "std": None, "n": 1}
    assert metrics.aggregate([None])["mean"] is None


def test_report_tiers_families_and_sources():
    f = _frame()
    mis = (f["negative_kind"] == "misassembled").to_numpy()
    inc = (f["negative_kind"] == "incomplete").to_numpy()
    # subtle: the misassembled negatives of f1 and f2, plus as many positives (unflagged)
    f["subtle"] = mis & f["furniture_id"].isin(["f1", "f2"]).to_numpy()
    f["ambiguous"] = False
    s = np.where(f["label"] == 1, 0.8, 0.3)
    s[mis] = 0.9
    s[inc] = 0.1
    fam = np.array([("wrong_angle",) if m and i % 2 else ("wrong_end",) if m else ()
                    for i, m in enumerate(mis)], dtype=object)
    src = np.where(f["furniture_id"] == "f3", "procedural", "ikea").astype(object)
    rep = metrics.report(f, s, task="t", split="test", n_resamples=30, families=fam,
                         sources=src)
    sub = rep["tiers"]["subtle"]
    assert rep["tiers"]["ambiguous"] is None  # no negative in it
    # 6 misassembled of f1, f2; no positive flagged: all 18 join (as for the hard tier)
    assert sub["metrics"]["n_negative"] == 6 and sub["metrics"]["n_positive"] == 18
    assert sub["metrics"]["auroc"]["value"] == 0.0
    assert set(sub) == {"metrics", "per_class", "per_kind", "per_family"}
    assert set(rep["per_family"]) == {"wrong_angle", "wrong_end"}
    n_fam = sum("wrong_angle" in x for x in fam)
    assert rep["per_family"]["wrong_angle"]["n_negative"] == n_fam
    assert set(rep["per_source"]) == {"ikea", "procedural"}
    assert rep["per_source"]["procedural"]["n_furniture"] == 1
    assert "subtle_roc" in rep["curves"]
