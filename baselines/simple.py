"""Sanity baselines: ``random``, ``constant`` and the dataset-bias probe ``bias-probe``.

``bias-probe`` never looks at the drawing: a gradient-boosting classifier trained on
the training pairs' trivial cloud statistics (bounding-box extent and corners, point
spread, centroid, mean radius). An incomplete assembly is smaller than the complete
one, so it separates many negatives; the hard tier exists to defeat it, and the
benchmark reports how well it still does there (it should sit near chance).
"""

from __future__ import annotations

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier
from threadpoolctl import threadpool_limits

from benchmark.data import PairSet
from benchmark.interfaces import Baseline
from benchmark.progress import track
from benchmark.registry import register_baseline
from builder.geometry import rng_for

STAT_NAMES = (
    "extent_x", "extent_y", "extent_z",
    "std_x", "std_y", "std_z",
    "centroid_x", "centroid_y", "centroid_z",
    "min_z", "max_z", "mean_radius",
)


@register_baseline("random")
class RandomScore(Baseline):
    """Uniform scores in [0, 1) from ``rng_for("random", seed, task, split)`` (AUROC ~ 0.5)."""

    description = "uniform random scores (seeded)"

    def predict(self, pairs: PairSet) -> np.ndarray:
        return rng_for("random", self.seed, pairs.task, pairs.split).random(len(pairs))


@register_baseline("constant")
class ConstantScore(Baseline):
    """The same score for every pair (0.5: everything predicted to conform)."""

    description = "the same score (0.5) for every pair"
    value = 0.5

    def predict(self, pairs: PairSet) -> np.ndarray:
        return np.full(len(pairs), self.value, dtype=np.float64)

    def config(self) -> dict:
        return {"value": self.value}


def cloud_statistics(points: np.ndarray) -> np.ndarray:
    """Trivial statistics of point clouds (names: :data:`STAT_NAMES`).

    Parameters
    ----------
    points : (n, m, 3) float32

    Returns
    -------
    stats : (n, 12) float64
    """
    p = np.asarray(points, dtype=np.float64)
    lo, hi = p.min(axis=1), p.max(axis=1)
    centroid = p.mean(axis=1)
    radius = np.linalg.norm(p - centroid[:, None, :], axis=2).mean(axis=1)
    return np.column_stack([hi - lo, p.std(axis=1), centroid, lo[:, 2], hi[:, 2], radius])


def pair_statistics(pairs: PairSet, chunk: int = 2048) -> np.ndarray:
    """:func:`cloud_statistics` of each pair's cloud, computed once per state and memoized.

    Returns
    -------
    stats : (len(pairs), 12) float64
    """
    memo = pairs.data.memo.setdefault("cloud-statistics", {})
    ids = pairs.frame["state_id"].to_numpy()
    todo = [s for s in dict.fromkeys(ids) if s not in memo]
    blocks = range(0, len(todo), chunk)
    for start in track(blocks, f"cloud statistics ({pairs.split})", total=len(blocks)):
        block = todo[start : start + chunk]
        pts, _ = pairs.data.clouds(block)
        for s, row in zip(block, cloud_statistics(pts), strict=True):
            memo[s] = row
    return np.stack([memo[s] for s in ids]) if len(ids) else np.empty((0, len(STAT_NAMES)))


@register_baseline("bias-probe")
class BiasProbe(Baseline):
    """Gradient boosting on trivial cloud statistics; never looks at the drawing."""

    trains = True
    description = "gradient boosting on cloud extent/spread/centroid (ignores the drawing)"
    max_iter = 200
    max_leaf_nodes = 15
    learning_rate = 0.1

    def fit(self, pairs: PairSet) -> None:
        x = pair_statistics(pairs)
        self.model = HistGradientBoostingClassifier(
            max_iter=self.max_iter,
            max_leaf_nodes=self.max_leaf_nodes,
            learning_rate=self.learning_rate,
            early_stopping=False,
            random_state=self.seed,
        )
        with threadpool_limits(1):  # small data: OpenMP threads were 9x slower on busy cores
            self.model.fit(x, pairs.labels)

    def predict(self, pairs: PairSet) -> np.ndarray:
        if not hasattr(self, "model"):
            raise RuntimeError("bias-probe: predict() before fit()")
        x = pair_statistics(pairs)
        with threadpool_limits(1):
            return self.model.predict_proba(x)[:, 1].astype(np.float64)

    def config(self) -> dict:
        return {
            "classifier": "sklearn HistGradientBoostingClassifier",
            "features": list(STAT_NAMES),
            "max_iter": self.max_iter,
            "max_leaf_nodes": self.max_leaf_nodes,
            "learning_rate": self.learning_rate,
        }
