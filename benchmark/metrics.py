"""Conformity metrics with cluster-bootstrap intervals.

Point values come from scikit-learn (``accuracy_score``, ``balanced_accuracy_score``,
``roc_auc_score``, ``average_precision_score``, ``f1_score``, ``confusion_matrix``).
A score ``>= THRESHOLD`` (0.5) predicts "conforms".

Intervals: a two-stage bootstrap that resamples the drawn furniture with replacement,
then the pairs of each drawn copy with replacement (pairs of one furniture are not
independent), 95% percentile interval. A resample is a vector of pair counts, so
each replicate metric is the metric with those counts as ``sample_weight``.
Calling scikit-learn once per replicate costs ~12 ms per 10k pairs (1000 replicates x
~15 breakdowns is minutes per run), so :func:`replicate_metrics` evaluates the same
weighted definitions for all replicates at once; ``tests/benchmark/test_metrics.py``
checks it against scikit-learn's weighted kernels.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd
from sklearn import metrics as skm
from threadpoolctl import threadpool_limits

from benchmark.tasks import hard_mask
from builder import schema
from builder.geometry import rng_for

METRICS = ("accuracy", "balanced_accuracy", "auroc", "average_precision", "f1")
#: The assembly tasks' metrics (:mod:`benchmark.assembly_tasks`), each with an interval.
ASSEMBLY_METRICS = ("success_rate", "correct_connection_rate", "episode_length", "return",
                    "dead_end_rate", "invalid_rate")
THRESHOLD = 0.5
#: Replicates are drawn in blocks of this size: fixed, so intervals don't depend on memory.
_BLOCK = 200


def _both_classes(y: np.ndarray) -> bool:
    return bool(len(y)) and 0 < int(np.sum(y)) < len(y)


def point_metrics(
    labels: np.ndarray, scores: np.ndarray, *, threshold: float = THRESHOLD, sample_weight=None
) -> dict[str, float]:
    """The five metrics by scikit-learn.

    Parameters
    ----------
    labels : (n,) int
    scores : (n,) float64
    sample_weight : (n,) float, optional

    Returns
    -------
    metrics : dict
        Metric name -> value (NaN where undefined: a single class present).
    """
    y = np.asarray(labels).astype(np.int64)
    s = np.asarray(scores, dtype=np.float64)
    w = None if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
    if w is not None:  # zero-weight rows are absent rows
        keep = w > 0
        y, s, w = y[keep], s[keep], w[keep]
    if not _both_classes(y):
        return dict.fromkeys(METRICS, float("nan"))
    pred = (s >= threshold).astype(np.int64)
    return {
        "accuracy": float(skm.accuracy_score(y, pred, sample_weight=w)),
        "balanced_accuracy": float(skm.balanced_accuracy_score(y, pred, sample_weight=w)),
        "auroc": float(skm.roc_auc_score(y, s, sample_weight=w)),
        "average_precision": float(skm.average_precision_score(y, s, sample_weight=w)),
        "f1": float(skm.f1_score(y, pred, sample_weight=w, zero_division=0)),
    }


def confusion(labels: np.ndarray, scores: np.ndarray, *, threshold: float = THRESHOLD) -> list:
    """``[[tn, fp], [fn, tp]]`` (rows: true label 0/1; columns: predicted 0/1)."""
    pred = (np.asarray(scores) >= threshold).astype(np.int64)
    cm = skm.confusion_matrix(np.asarray(labels).astype(np.int64), pred, labels=[0, 1])
    return cm.astype(int).tolist()


def replicate_metrics(
    labels: np.ndarray, scores: np.ndarray, weights: np.ndarray, *, threshold: float = THRESHOLD,
    presorted: bool = False,
) -> dict[str, np.ndarray]:
    """The five metrics under many weightings at once (the bootstrap replicates).

    Same definitions as scikit-learn with ``sample_weight``: ROC and precision-recall
    curves over the distinct score values (tied scores form one step), AUROC by the
    trapezoidal rule, AP as ``sum_k (R_k - R_{k-1}) P_k``.

    Parameters
    ----------
    labels : (n,) int
    scores : (n,) float64
    weights : (b, n) float64
        One weighting per replicate (bootstrap counts).
    presorted : bool
        ``weights`` columns are already in :func:`score_order` (saves a gather).

    Returns
    -------
    metrics : dict
        Metric name -> ``(b,) float64``; NaN where a replicate holds a single class.
    """
    s = np.asarray(scores, dtype=np.float64)
    order = score_order(s)
    y = np.asarray(labels).astype(np.float64)[order][:, None]
    s = s[order]
    # work on (n, b): every step runs along pairs with replicates contiguous
    w = np.asarray(weights, dtype=np.float64).T
    w = np.ascontiguousarray(w if presorted else w[order])
    starts = np.r_[0, np.flatnonzero(np.diff(s)) + 1]
    # per distinct score (descending): weight of positives and of all pairs
    pos, tot = w * y, w
    if len(starts) < len(s):  # ties: one ROC/PR step per distinct score
        pos, tot = np.add.reduceat(pos, starts, axis=0), np.add.reduceat(w, starts, axis=0)
    neg = tot - pos
    tps = np.cumsum(pos, axis=0)
    fps = np.cumsum(neg, axis=0)
    p, n = tps[-1], fps[-1]
    ok = (p > 0) & (n > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        # trapezoid step g: (fpr_g - fpr_{g-1}) (tpr_g + tpr_{g-1}) / 2, tps_{g-1} = tps_g - pos_g
        auroc = np.einsum("gb,gb->b", neg, 2.0 * tps - pos) / (2.0 * p * n)
        ps = tps + fps
        precision = np.divide(tps, ps, out=np.zeros_like(tps), where=ps > 0)
        ap = np.einsum("gb,gb->b", pos, precision) / p
        pred = (s >= threshold)[:, None]
        cells = np.concatenate([y * pred, y * ~pred, (1 - y) * pred, (1 - y) * ~pred], axis=1)
        tp, fn, fp, tn = cells.T @ w
        acc = (tp + tn) / (tp + tn + fp + fn)
        bacc = (tp / (tp + fn) + tn / (tn + fp)) / 2.0
        denom = 2 * tp + fp + fn
        f1 = np.divide(2 * tp, denom, out=np.zeros_like(tp), where=denom > 0)
    out = {"accuracy": acc, "balanced_accuracy": bacc, "auroc": auroc,
           "average_precision": ap, "f1": f1}
    return {k: np.where(ok, v, np.nan) for k, v in out.items()}


def score_order(scores: np.ndarray) -> np.ndarray:
    """``(n,) int64`` positions by descending score (stable)."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="mergesort")


def cluster_bootstrap_weights(
    groups: np.ndarray, n_resamples: int, rng: np.random.Generator, order: np.ndarray | None = None
) -> np.ndarray:
    """Pair counts of a two-stage bootstrap: furniture with replacement, then pairs.

    Each replicate draws ``G`` furniture from the ``G`` present (with replacement);
    each drawn copy of furniture ``f`` draws ``n_f`` of its pairs (with replacement).

    Parameters
    ----------
    groups : (n,) object or int
        The cluster of each pair (the drawn furniture id).
    n_resamples : int
    rng : numpy.random.Generator
    order : (n,) int, optional
        Write column ``j`` for pair ``order[j]`` (counts come out permuted; the draws
        are the same).

    Returns
    -------
    counts : (n_resamples, n) float64
    """
    _, inverse = np.unique(np.asarray(groups), return_inverse=True)
    col = np.empty(len(inverse), np.int64)
    col[order if order is not None else np.arange(len(inverse))] = np.arange(len(inverse))
    members = [col[inverse == g] for g in range(inverse.max() + 1)] if len(inverse) else []
    n_groups = len(members)
    # filled as (n, b): scattering whole rows is much faster than scattering columns
    out = np.zeros((len(inverse), n_resamples), np.float64)
    # stage 1: how many copies of each furniture every replicate draws
    picks = np.stack([np.bincount(r, minlength=n_groups)
                      for r in rng.integers(0, n_groups, (n_resamples, n_groups))])
    # stage 2, one furniture at a time for all replicates: picks[b, g] * n_g pair draws
    for g, idx in enumerate(members):
        m = len(idx)
        reps = np.repeat(np.arange(n_resamples), picks[:, g] * m)
        draws = rng.integers(0, m, len(reps))
        counts = np.bincount(reps * m + draws, minlength=n_resamples * m)
        out[idx] = counts.reshape(n_resamples, m).T
    return out.T


def summarize(
    labels: np.ndarray,
    scores: np.ndarray,
    groups: np.ndarray,
    *,
    n_resamples: int,
    rng: np.random.Generator,
    threshold: float = THRESHOLD,
) -> dict:
    """Metrics with 95% intervals on one set of pairs.

    Returns
    -------
    summary : dict
        ``{metric: {"value": float, "ci95": [lo, hi]}}`` for :data:`METRICS`, plus
        ``confusion_matrix`` ``[[tn, fp], [fn, tp]]``, ``n``, ``n_positive``,
        ``n_negative``, ``n_furniture``. Undefined values are ``None``.
    """
    y = np.asarray(labels).astype(np.int64)
    s = np.asarray(scores, dtype=np.float64)
    values = point_metrics(y, s, threshold=threshold)
    reps: dict[str, list] = {k: [] for k in METRICS}
    if n_resamples > 0 and _both_classes(y):
        order = score_order(s)
        for start in range(0, n_resamples, _BLOCK):
            w = cluster_bootstrap_weights(groups, min(_BLOCK, n_resamples - start), rng, order)
            for k, v in replicate_metrics(y, s, w, threshold=threshold, presorted=True).items():
                reps[k].append(v)
    out: dict = {}
    for k in METRICS:
        r = np.concatenate(reps[k]) if reps[k] else np.empty(0)
        r = r[np.isfinite(r)]
        ci = [_num(np.percentile(r, 2.5)), _num(np.percentile(r, 97.5))] if len(r) else None
        out[k] = {"value": _num(values[k]), "ci95": ci}
    out["confusion_matrix"] = confusion(y, s, threshold=threshold)
    out["n"] = int(len(y))
    out["n_positive"] = int(y.sum())
    out["n_negative"] = int(len(y) - y.sum())
    out["n_furniture"] = int(len(np.unique(np.asarray(groups))))
    return out


def _num(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def roc_points(labels: np.ndarray, scores: np.ndarray, max_points: int = 256) -> dict:
    """A ROC curve thinned to at most ``max_points`` points (for plots), by scikit-learn."""
    y = np.asarray(labels).astype(np.int64)
    if not _both_classes(y):
        return {"fpr": [], "tpr": []}
    fpr, tpr, _ = skm.roc_curve(y, np.asarray(scores, dtype=np.float64))
    if len(fpr) > max_points:
        keep = np.unique(np.linspace(0, len(fpr) - 1, max_points).round().astype(np.int64))
        fpr, tpr = fpr[keep], tpr[keep]
    return {"fpr": np.round(fpr, 5).tolist(), "tpr": np.round(tpr, 5).tolist()}


def _versus(y, s, groups, neg: np.ndarray, n_resamples: int, rng) -> dict:
    """Positives vs the negatives ``neg``, among the drawn furniture that have such negatives."""
    having = np.unique(groups[neg])
    m = np.isin(groups, having) & ((y == 1) | neg)
    return summarize(y[m], s[m], groups[m], n_resamples=n_resamples, rng=rng)


def _breakdowns(
    frame: pd.DataFrame, s: np.ndarray, n_resamples: int, keys: tuple,
    families: np.ndarray | None = None,
) -> dict:
    y = frame["label"].to_numpy()
    groups = frame["furniture_id"].to_numpy()
    out: dict = {"metrics": summarize(
        y, s, groups, n_resamples=n_resamples, rng=rng_for("bootstrap", *keys, "all"))}
    per_class = {}
    for cls in sorted(frame["class"].unique()):
        m = (frame["class"] == cls).to_numpy()
        per_class[cls] = summarize(y[m], s[m], groups[m], n_resamples=n_resamples,
                                   rng=rng_for("bootstrap", *keys, "class", cls))
    out["per_class"] = per_class
    per_kind = {}
    kinds = frame["negative_kind"].to_numpy()
    for kind in schema.PAIR_KINDS[1:]:
        # positives vs this kind, among the drawn furniture that have such negatives
        having = np.unique(groups[kinds == kind])
        if not len(having):
            continue
        m = np.isin(groups, having) & ((y == 1) | (kinds == kind))
        per_kind[kind] = summarize(y[m], s[m], groups[m], n_resamples=n_resamples,
                                   rng=rng_for("bootstrap", *keys, "kind", kind))
    out["per_kind"] = per_kind
    if families is not None:
        # misassembled negatives by error family (a state may commit several)
        per_family = {}
        for fam in schema.ERROR_FAMILIES:
            neg = (y == 0) & np.array([fam in f for f in families], dtype=bool)
            if neg.any():
                per_family[fam] = _versus(y, s, groups, neg, n_resamples,
                                          rng_for("bootstrap", *keys, "family", fam))
        out["per_family"] = per_family
    return out


#: Tiers by difficulty (flags of the pairs table), reported beside ``hard``.
DIFFICULTY_TIERS = ("subtle", "ambiguous")


def tier_mask(frame: pd.DataFrame, tier: str) -> np.ndarray | None:
    """``(n,) bool`` membership of a difficulty tier; ``None`` when no negative is in it.

    The flagged rows; if no positive is flagged, every positive joins (as :func:`hard_mask`).
    """
    if tier not in frame.columns:
        return None
    flag = frame[tier].to_numpy(bool).copy()
    pos = frame["label"].to_numpy() == 1
    if not (flag & ~pos).any():
        return None
    if not (flag & pos).any():
        flag |= pos
    return flag


def report(
    frame: pd.DataFrame, scores: np.ndarray, *, task: str, split: str, n_resamples: int,
    families: np.ndarray | None = None, sources: np.ndarray | None = None,
) -> dict:
    """Everything a result records about one run's scores.

    Parameters
    ----------
    frame : DataFrame
        The evaluated pairs (columns of :data:`builder.schema.PAIRS`).
    scores : (n,) float64
        One score per row of ``frame``, in [0, 1].
    task, split : str
        Seed the bootstrap, so every baseline of a task is resampled alike (paired).
    n_resamples : int
    families : (n,) object, optional
        Error families of each pair's state (a sequence per row, empty for
        non-misassembled states): adds ``per_family`` to every breakdown.
    sources : (n,) object, optional
        Source of each drawn furniture (``ikea``, ``procedural``): adds ``per_source``
        (each shaped like a ``per_class`` entry; one entry when all share a source).

    Returns
    -------
    report : dict
        ``metrics``, ``per_class``, ``per_kind``, ``per_family`` (full list), ``hard``
        (the same on the hard tier), ``tiers`` (``subtle``, ``ambiguous``: the same
        again, ``None`` where the pairs have no such tier), ``per_source`` and
        ``curves`` (ROC points of the full list and of each tier).
    """

    s = np.asarray(scores, dtype=np.float64)
    fam = None if families is None else np.asarray(families, dtype=object)
    y = frame["label"].to_numpy()
    curves = {"roc": roc_points(y, s)}
    # small products: BLAS threads only add contention (measured 40x slower on 2 busy cores)
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore", category=UserWarning)
        full = _breakdowns(frame, s, n_resamples, (task, split), fam)
        hard = hard_mask(frame)
        hard_part = _breakdowns(frame[hard], s[hard], n_resamples, (task, split, "hard"),
                                None if fam is None else fam[hard])
        curves["hard_roc"] = roc_points(y[hard], s[hard])
        tiers = {}
        for tier in DIFFICULTY_TIERS:
            m = tier_mask(frame, tier)
            if m is None:
                tiers[tier] = None
                continue
            tiers[tier] = _breakdowns(frame[m], s[m], n_resamples, (task, split, tier),
                                      None if fam is None else fam[m])
            curves[f"{tier}_roc"] = roc_points(y[m], s[m])
        out = {**full, "hard": hard_part, "tiers": tiers, "curves": curves}
        if sources is not None:
            src = np.asarray(sources, dtype=object)
            groups = frame["furniture_id"].to_numpy()
            out["per_source"] = {
                name: summarize(y[src == name], s[src == name], groups[src == name],
                                n_resamples=n_resamples,
                                rng=rng_for("bootstrap", task, split, "source", name))
                for name in sorted(set(src))
            }
    return out


def aggregate(values: Sequence[float | None]) -> dict:
    """Mean and sample standard deviation over seeds (``None`` values are skipped).

    Returns
    -------
    agg : dict
        ``{"mean", "std", "n"}``; ``std`` is ``None`` for fewer than two values.
    """
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if not len(v):
        return {"mean": None, "std": None, "n": 0}
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if len(v) > 1 else None,
        "n": int(len(v)),
    }
