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


def summarize(shuffled_report: dict, unshuffled_auroc: float | None) -> dict:
    """The ``ablation.shuffled_drawing`` entry of a result from the shuffled scores' report.

    ``auroc`` ({value, ci95}) overall, ``per_class`` AUROC values, the ``hard`` tier's
    AUROC, and ``drop`` = unshuffled minus shuffled AUROC (``None`` if undefined).
    """
    auroc = shuffled_report["metrics"]["auroc"]
    value = auroc.get("value")
    return {
        "auroc": auroc,
        "per_class": {c: m["auroc"].get("value")
                      for c, m in sorted(shuffled_report["per_class"].items())},
        "hard_auroc": shuffled_report["hard"]["metrics"]["auroc"].get("value"),
        "drop": None if value is None or unshuffled_auroc is None
        else round(unshuffled_auroc - value, 6),
        "shuffle": "drawings (view_id, furniture_id) permuted among the pairs of each class, "
                   "rng_for('shuffled-drawing', task, split)",
    }
