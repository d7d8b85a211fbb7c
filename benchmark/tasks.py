"""Benchmark tasks: deterministic pair lists per split.

``conformity``
    The builder's pairs table (``tables/pairs.parquet``) as it is: per split, balanced
    positives and negatives, negatives stratified by kind (``incomplete``,
    ``misassembled``, ``other_furniture`` = the complete assembly of another furniture
    of the same class) and a ``hard`` flag. The benchmark reads it, never re-creates it.

``conformity-thesis``
    The class-level pairing of the AssembleRL-2D thesis, built here from the states and
    views tables: a drawing of furniture F is paired with the point clouds of the states
    of every furniture of F's class in the same split; label 1 iff the cloud is F's
    complete state. Per split and drawn furniture F:

    - negatives: every state of F's class and split except F's complete state, each
      once, drawn at an azimuth sampled uniformly from F's views
      (``rng_for("conformity-thesis", split, F)``); kind: the state's own kind when it
      is a state of F, ``other_furniture`` otherwise (any state of another furniture);
    - positives: F's complete state, as many as F's negatives (balanced), cycling
      through F's views in a seeded permutation;
    - hard tier: all positives, misassembled states of F with every part placed, and
      complete states of the other furniture of the class (kinds only: unlike the
      builder's pairs, no matching on trivial statistics).

    Pair ids: ``<F>/neg/<state_id>`` and ``<F>/pos/<k:05d>``.

Both tasks train on ``train`` and are evaluated on ``test`` (unseen furniture).
"""

from __future__ import annotations

import abc

import numpy as np
import pandas as pd

from benchmark.data import BenchmarkData, PairSet
from benchmark.registry import register_task
from builder import schema
from builder.errors import DatasetError
from builder.geometry import rng_for

PAIR_COLUMNS = [f.name for f in schema.PAIRS]


def hard_mask(frame: pd.DataFrame) -> np.ndarray:
    """``(n,) bool`` hard-tier membership.

    The rows flagged ``hard``; if no positive is flagged (a table that flags hard
    negatives only), every positive joins, so the tier can be scored.
    """
    hard = frame["hard"].to_numpy(bool).copy()
    pos = frame["label"].to_numpy() == 1
    if not (hard & pos).any():
        hard |= pos
    return hard


class Task(abc.ABC):
    """A conformity task: a named, deterministic pair list per split."""

    name: str = ""
    description: str = ""
    kind: str = "conformity"
    train_split: str = "train"
    eval_split: str = "test"

    @abc.abstractmethod
    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        """The split's pairs, columns :data:`PAIR_COLUMNS` (any order of rows)."""

    def pairs(self, data: BenchmarkData, split: str) -> PairSet:
        """The split's pairs as a :class:`PairSet`, validated, sorted by ``pair_id``, memoized."""
        split = schema.split_name(split)  # "val" still means validation
        key = ("task", self.name, split)
        if key not in data.memo:
            frame = self.build(data, split)
            _validate(frame, f"{data.root}: task {self.name!r}, split {split!r}")
            data.memo[key] = PairSet(data, frame[PAIR_COLUMNS], task=self.name, split=split)
        return data.memo[key]

    def __repr__(self) -> str:
        return f"<task {self.name}>"


def _validate(frame: pd.DataFrame, where: str) -> None:
    missing = [c for c in PAIR_COLUMNS if c not in frame.columns]
    if missing:
        raise DatasetError(f"{where}: pairs lack columns {', '.join(missing)}")
    if frame.empty:
        raise DatasetError(f"{where}: no pairs")
    dup = frame["pair_id"][frame["pair_id"].duplicated()]
    if len(dup):
        raise DatasetError(f"{where}: {len(dup)} duplicate pair ids, e.g. {dup.iloc[0]!r}")
    labels = frame["label"].to_numpy()
    if not np.isin(labels, (0, 1)).all():
        raise DatasetError(f"{where}: labels other than 0/1")
    kinds = frame["negative_kind"]
    bad = kinds[~kinds.isin(schema.PAIR_KINDS)]
    if len(bad):
        raise DatasetError(f"{where}: unknown negative_kind {bad.iloc[0]!r}")
    if ((labels == 1) != (kinds == "positive").to_numpy()).any():
        raise DatasetError(f"{where}: label 1 iff negative_kind 'positive' does not hold")
    if labels.min() == labels.max():
        raise DatasetError(f"{where}: pairs of one label only")


class Conformity(Task):
    name = "conformity"
    description = (
        "drawing + point cloud -> is the cloud the drawn furniture, complete and correct? "
        "Builder pairs: balanced, negatives stratified (incomplete, misassembled, other furniture)"
    )

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        p = data.pairs
        return p[p["split"] == split]


class ConformityThesis(Task):
    name = "conformity-thesis"
    description = (
        "the thesis' class-level pairing: a drawing of F vs every state of F's class; "
        "positive iff F's complete state"
    )

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        st = data.states
        st = st[st["split"] == split].sort_values("state_id", kind="stable")
        vw = data.views
        vw = vw[vw["split"] == split].sort_values(["furniture_id", "azimuth"], kind="stable")
        views_of = {f: g["view_id"].to_numpy() for f, g in vw.groupby("furniture_id", sort=True)}
        parts = []
        for cls, pool in st.groupby("class", sort=True):
            for f in sorted(pool["furniture_id"].unique()):
                complete = pool[(pool["furniture_id"] == f) & (pool["kind"] == "complete")]
                if len(complete) != 1:
                    raise DatasetError(
                        f"{data.root}: furniture {f!r} has {len(complete)} complete states, not 1"
                    )
                views = views_of.get(f)
                if views is None or not len(views):
                    raise DatasetError(f"{data.root}: furniture {f!r} has no {split} views")
                pos_id = complete["state_id"].iloc[0]
                neg = pool[pool["state_id"] != pos_id]
                n = len(neg)
                if n == 0:
                    continue
                rng = rng_for("conformity-thesis", schema.split_seed_key(split), f)
                neg_views = views[rng.integers(0, len(views), n)]
                pos_views = np.tile(rng.permutation(views), -(-n // len(views)))[:n]
                own = (neg["furniture_id"] == f).to_numpy()
                kind = np.where(own, neg["kind"].to_numpy(object), "other_furniture")
                full = (neg["n_placed"] == neg["n_parts"]).to_numpy()
                hard = np.where(
                    own, (neg["kind"] == "misassembled").to_numpy() & full,
                    (neg["kind"] == "complete").to_numpy(),
                )
                common = {"split": split, "furniture_id": f, "class": cls}
                parts.append(pd.DataFrame({
                    "pair_id": [f"{f}/neg/{s}" for s in neg["state_id"]],
                    **common,
                    "view_id": neg_views,
                    "state_id": neg["state_id"].to_numpy(),
                    "state_furniture_id": neg["furniture_id"].to_numpy(),
                    "label": np.zeros(n, np.int8),
                    "negative_kind": kind,
                    "hard": hard,
                }))
                parts.append(pd.DataFrame({
                    "pair_id": [f"{f}/pos/{k:05d}" for k in range(n)],
                    **common,
                    "view_id": pos_views,
                    "state_id": pos_id,
                    "state_furniture_id": f,
                    "label": np.ones(n, np.int8),
                    "negative_kind": "positive",
                    "hard": True,
                }))
        if not parts:
            raise DatasetError(f"{data.root}: no states in split {split!r}")
        return pd.concat(parts, ignore_index=True)


CONFORMITY = register_task(Conformity())
CONFORMITY_THESIS = register_task(ConformityThesis())
