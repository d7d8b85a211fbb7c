"""The shuffled-drawing ablation of learned conformity baselines.

A model that scores (drawing, cloud) pairs from the cloud alone (or from the class)
loses nothing when each pair's drawing is replaced by another pair's drawing of the
same furniture class; one that reads the drawing falls toward chance. The runner
scores every baseline that trains (:attr:`Baseline.trains`) a second time on the
shuffled pairs and stores ``ablation.shuffled_drawing`` in its result.

The shuffle is a permutation of the drawing side of the pairs (``view_id`` and the
drawn ``furniture_id``) within each class, from ``rng_for("shuffled-drawing", task,
split)``: the same for every baseline and seed of a task, so their drops compare.
Clouds, labels, kinds and the hard tier stay with their pairs.

How far a model can drop depends on the split, not only on the model: where a class
has one furniture, the shuffle only trades views of that furniture, which a reader of
the drawing must still accept. :func:`reader_bound` gives, for the same shuffle, the
drop of a *perfect* reader (score 1 for the complete state of the furniture drawn, 0
otherwise), stored beside the model's as ``perfect_reader``: on a test split of four
furniture in three classes it is about 0.1, on one of ten or more per class about 0.45.
"""

from __future__ import annotations

import numpy as np

from benchmark.data import PairSet
from builder.geometry import rng_for

#: The columns that describe a pair's drawing (permuted together).
DRAWING_COLUMNS = ("furniture_id", "view_id")


def shuffled_drawings(pairs: PairSet) -> PairSet:
    """``pairs`` with the drawings permuted among the pairs of each class.

    Returns a new :class:`PairSet` of the same pairs in the same order; row ``i`` keeps
    its ``pair_id``, ``state_id``, ``label``, ``negative_kind``, ``hard`` and ``class``
    and takes the drawing (``view_id``, ``furniture_id``) of another row of its class.
    """
    f = pairs.frame.copy()
    rng = rng_for("shuffled-drawing", pairs.task, pairs.split)
    cols = list(DRAWING_COLUMNS)
    classes = f["class"].to_numpy(str)
    drawing = f[cols].to_numpy(object)
    out = drawing.copy()
    for cls in sorted(set(classes.tolist())):
        idx = np.flatnonzero(classes == cls)
        out[idx] = drawing[rng.permutation(idx)]
    f[cols] = out
    return PairSet(pairs.data, f, task=pairs.task, split=pairs.split)


def reader_bound(pairs: PairSet, shuffled: PairSet) -> dict | None:
    """A perfect drawing reader's AUROC on the shuffled pairs and its drop from 1.

    The reader scores 1 where the pair's cloud is the complete state of the furniture
    its drawing shows (a positive whose drawing stayed with its own furniture) and 0
    elsewhere, so it scores AUROC 1 on ``pairs``; on ``shuffled`` (ties count half) its
    AUROC is ``0.5 + 0.5 * k``, ``k`` the share of positives that kept a drawing of their
    own furniture. ``None`` where the pairs lack a class (or say no cloud's furniture).
    """
    # lazy: scikit-learn is only needed for this figure
    from sklearn.metrics import roc_auc_score

    a, b = pairs.frame, shuffled.frame
    y = a["label"].to_numpy().astype(np.int64)
    if "state_furniture_id" not in a or not 0 < int(y.sum()) < len(y):
        return None
    own = b["furniture_id"].to_numpy(str) == a["state_furniture_id"].to_numpy(str)
    value = float(roc_auc_score(y, (y == 1) & own))
    return {"auroc": round(value, 6), "drop": round(1.0 - value, 6),
            "reader": "1 for the complete state of the drawn furniture, else 0"}


def summarize(shuffled_report: dict, unshuffled_auroc: float | None,
              bound: dict | None = None) -> dict:
    """The ``ablation.shuffled_drawing`` entry of a result from the shuffled scores' report.

    ``auroc`` ({value, ci95}) overall, ``per_class`` AUROC values, the ``hard`` tier's
    AUROC, ``drop`` = unshuffled minus shuffled AUROC (``None`` if undefined), and
    ``perfect_reader`` (:func:`reader_bound` of the same shuffle) where given.
    """
    auroc = shuffled_report["metrics"]["auroc"]
    value = auroc.get("value")
    extra = {} if bound is None else {"perfect_reader": bound}
    return {
        "auroc": auroc,
        "per_class": {c: m["auroc"].get("value")
                      for c, m in sorted(shuffled_report["per_class"].items())},
        "hard_auroc": shuffled_report["hard"]["metrics"]["auroc"].get("value"),
        "drop": None if value is None or unshuffled_auroc is None
        else round(unshuffled_auroc - value, 6),
        "shuffle": "drawings (view_id, furniture_id) permuted among the pairs of each class, "
                   "rng_for('shuffled-drawing', task, split)",
        **extra,
    }
