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
      builder's pairs, no matching on trivial statistics);
    - no difficulty tiers (``subtle``/``ambiguous`` are false, the difficulty columns
      NaN): its azimuths are drawn here, the builder measured its own pairs only.

    Pair ids: ``<F>/neg/<state_id>`` and ``<F>/pos/<k:05d>``.

``conformity-ivar``
    One furniture's own states (chair_ivar_0668, the thesis' RL furniture: its reward
    model was trained on Ivar's states): the dataset's, extended by the states an
    agent meets (:mod:`benchmark.own_states`: every successor of a correct state and
    the states of 1000 seeded random episodes; IKEA assets needed). For a reward
    model, label 1 iff the cloud is a *correct* assembly of the drawn furniture so
    far (kind ``complete`` or ``incomplete``: every placed part where a part of its
    group belongs), 0 if any part is misplaced (``misassembled``). (Label 1 for the
    complete state alone, as in ``conformity``, gives a reward that is flat until the
    last part: every partial assembly scores 0, right or wrong.) The states other
    than the complete one are divided into ``train`` / ``validation`` / ``test`` by
    :func:`own_state_division`:
    within each stratum (kind, parts placed), a permutation from
    ``rng_for("own-states", furniture, kind, n_placed)``; position ``k`` of ``n`` goes
    to ``train`` when ``(k + 0.5) / n < 0.7``, else ``validation`` when below 0.8, else
    ``test`` (70/10/20 per stratum); the complete state is in every split. Per split,
    each misassembled state is shown with :data:`OWN_VIEWS_PER_STATE` drawings of the
    furniture (azimuths drawn uniformly, ``rng_for("own-states", furniture, split)``);
    positives, as many, cycle through the split's correct states (the complete one
    included) and, independently, through the drawings, each in a seeded permutation.
    Drawings of every azimuth the dataset has of the furniture for ``train`` and
    ``validation``, the test protocol's front views (:func:`builder.camera.view_azimuths`,
    0-89) for ``test``. Hard tier: positives and misassembled states with every part
    placed; no difficulty tiers. Pair ids ``<F>/<split>/neg/<state_id>/<r>`` and
    ``<F>/<split>/pos/<k:05d>``.

``conformity-progress``
    The ``conformity-ivar`` labelling over every furniture of a split, from the
    dataset's states alone (no assets): a drawing of F with a state of F, label 1 iff
    the state is correct so far (``complete`` or ``incomplete``), 0 if ``misassembled``
    -- the reward model of the ``assembly`` task on unseen furniture (trained on the
    ``train`` furniture, e.g. version 2's 569). Per furniture F of the split: up to
    :data:`PROGRESS_NEGATIVES` of its misassembled states (a seeded choice, so no
    furniture outweighs the rest by its state count), each with one drawing of F at an
    azimuth drawn uniformly from F's views of the split; positives, as many, cycle
    through F's correct states and, independently, F's views, each in a seeded
    permutation (all from ``rng_for("conformity-progress", split, F)``). Hard tier:
    positives and misassembled states with every part placed; no difficulty tiers.
    Pair ids ``<F>/neg/<state_id>`` and ``<F>/pos/<k:05d>``.

``conformity-decisions``
    ``conformity-progress``'s pairs plus the attaches an agent ranks: per furniture F of
    the split, the successors of every state on one random correct assembly
    (:func:`benchmark.own_states.decision_states`; the environment, hence the IKEA
    meshes for IKEA furniture); up to :data:`DECISION_NEGATIVES` of the misassembled
    ones, each with one drawing of F, and as many positives cycling through the correct
    states met, labelled and drawn as in ``conformity-progress`` (from
    ``rng_for("conformity-decisions", split, F)``). Pair ids ``<F>/dec/neg/<state_id>``
    and ``<F>/dec/pos/<k:05d>``.

``conformity-reader``
    ``conformity-progress``'s pairs plus negatives that differ from a positive in the
    drawing only: per furniture F of the split, up to :data:`READER_NEGATIVES` of its
    positive pairs whose state has two or more parts placed (a seeded choice), each
    with the drawing of another furniture G of F's class in the split (drawn uniformly)
    at the positive's azimuth, label 0, kind ``other_furniture`` (``furniture_id`` G,
    ``state_furniture_id`` F; from ``rng_for("conformity-reader", split, F)``). A model
    that ignores the drawing cannot tell them from the positives. Pair ids
    ``<F>/read/<k:05d>``; these are in the hard tier.

``conformity-ranking``
    The decisions themselves, pair by pair: per furniture F of the split and per step of
    one random correct assembly (:func:`benchmark.own_states.decision_walk`), up to
    :data:`RANKING_RIGHT` of the distinct successors that keep it correct (label 1) and up
    to :data:`RANKING_WRONG` misassembled ones (label 0), all with one drawing of F at an
    azimuth drawn uniformly from F's front views of the split (azimuths 0-89, the test
    protocol's, where the environment draws its goal; all of F's views of the split if it
    has none there), from ``rng_for("conformity-ranking", split, F)``. Pair ids
    ``<F>/rank/<k:03d>/<state_id>``: the part before the last ``/`` names the decision
    (:func:`decision_of`), so a model can be trained to rank a decision's successors
    (viewmatch's ``loss=listwise``) and scored per decision.

``conformity``, ``conformity-thesis``, ``conformity-progress``, ``conformity-decisions``,
``conformity-reader`` and ``conformity-ranking`` train on ``train`` and are evaluated on
``test`` (unseen furniture); ``conformity-ivar`` holds one furniture's states out.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from benchmark.data import ASSETS_MEMO, BenchmarkData
from benchmark.interfaces import PAIR_COLUMNS, Task  # noqa: F401 - re-exported
from benchmark.registry import register_task
from builder import schema
from builder.camera import view_azimuths
from builder.errors import DatasetError
from builder.geometry import rng_for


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


class Conformity(Task):
    name = "conformity"
    description = (
        "drawing + point cloud -> is the cloud the drawn furniture, complete and correct? "
        "Builder pairs: balanced, negatives stratified (incomplete, misassembled, other furniture)"
    )

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        p = data.pairs
        return p[p["split"] == split]


#: The thesis pairing draws its own azimuths: no difficulty was measured for its pairs.
_NO_DIFFICULTY = {"outline_iou": np.nan, "line_f1": np.nan, "chamfer": np.nan,
                  "subtle": False, "ambiguous": False, "mined": False}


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
                    **_NO_DIFFICULTY,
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
                    **_NO_DIFFICULTY,
                }))
        if not parts:
            raise DatasetError(f"{data.root}: no states in split {split!r}")
        return pd.concat(parts, ignore_index=True)


#: Share of each stratum's states per split of :func:`own_state_division` (cumulative).
OWN_DIVISION = (("train", 0.7), ("validation", 0.8), ("test", 1.0))
#: Drawings per negative state, per split, in :class:`OwnStates`.
OWN_VIEWS_PER_STATE = {"train": 2, "validation": 1, "test": 1}


def own_state_division(states: pd.DataFrame, furniture_id: str) -> pd.Series:
    """The split (``train``/``validation``/``test``) of each state of one furniture.

    ``states``: the states table (any splits); returns a Series indexed by state id,
    the complete state excluded (it is every split's positive). See the module
    docstring (``conformity-ivar``).
    """
    mine = states[(states["furniture_id"] == furniture_id) & (states["kind"] != "complete")]
    out = {}
    for (kind, n_placed), g in mine.groupby(["kind", "n_placed"], sort=True):
        ids = np.sort(g["state_id"].to_numpy(str))
        order = rng_for("own-states", furniture_id, kind, int(n_placed)).permutation(len(ids))
        for k, i in enumerate(order):
            q = (k + 0.5) / len(ids)
            out[ids[i]] = next(name for name, upper in OWN_DIVISION if q < upper)
    return pd.Series(out, dtype=object).sort_index()


class OwnStates(Task):
    """One furniture's own states, held out by state (see the module docstring)."""

    kind = "conformity"
    #: its pairs need the IKEA meshes (a defaulted ``--tasks`` skips it without them)
    needs_assets = True

    def __init__(self, name: str, furniture_id: str):
        self.name = name
        self.furniture_id = furniture_id
        self.description = (
            f"{furniture_id}'s own states divided 70/10/20 into train/validation/test "
            "(the thesis' reward-model setting): is the cloud a correct assembly so far?"
        )

    def applies(self, data: BenchmarkData) -> bool:
        return bool((data.states["furniture_id"] == self.furniture_id).any())

    def extend(self, data: BenchmarkData) -> BenchmarkData:
        """The dataset with the furniture's states extended by the states an agent meets
        (:class:`benchmark.own_states.OwnStatesData`; needs the IKEA assets), memoized."""
        # lazy: the environment (renderer, physics) only when this task's pairs are built
        from benchmark.own_states import OwnStatesData

        if isinstance(data, OwnStatesData) and data.furniture_id == self.furniture_id:
            return data
        key = ("own-states", self.furniture_id)
        if key not in data.memo:
            data.memo[key] = OwnStatesData(
                data.root, self.furniture_id, assets=data.memo.get(ASSETS_MEMO)
            )
        return data.memo[key]

    def pairs(self, data: BenchmarkData, split: str):
        return super().pairs(self.extend(data), split)

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        f = self.furniture_id
        st = data.states[data.states["furniture_id"] == f].set_index("state_id")
        complete = st.index[st["kind"] == "complete"]
        if len(complete) != 1:
            raise DatasetError(f"{data.root}: task {self.name!r}: furniture {f!r} has "
                               f"{len(complete)} complete states, not 1")
        division = own_state_division(st.reset_index(), f)
        mine = st.loc[division.index[division == split]]
        neg = mine[mine["kind"] == "misassembled"]
        correct = np.concatenate([complete.to_numpy(str),
                                  mine.index[mine["kind"] != "misassembled"].to_numpy(str)])
        vw = data.views[data.views["furniture_id"] == f].sort_values("azimuth", kind="stable")
        if split == "test":
            vw = vw[vw["azimuth"].isin(view_azimuths("test"))]
        views = vw["view_id"].to_numpy()
        if not len(views) or not len(neg):
            raise DatasetError(f"{data.root}: task {self.name!r}: no {split} "
                               f"{'views' if len(neg) else 'misassembled states'} of {f!r}")
        r = OWN_VIEWS_PER_STATE[split]
        sid = np.repeat(neg.index.to_numpy(str), r)
        rep = np.tile(np.arange(r), len(neg))
        return _correct_so_far_pairs(
            f, st["class"].iloc[0], split, rng_for("own-states", f, split), views, correct,
            neg_states=sid, neg_pair_ids=[f"{f}/{split}/neg/{s}/{k}"
                                          for s, k in zip(sid, rep, strict=True)],
            neg_hard=np.repeat((neg["n_placed"] == neg["n_parts"]).to_numpy(), r),
            pos_prefix=f"{f}/{split}/pos")


def _correct_so_far_pairs(f: str, cls: str, split: str, rng: np.random.Generator,
                          views: np.ndarray, correct: np.ndarray, *, neg_states: np.ndarray,
                          neg_pair_ids: list[str], neg_hard: np.ndarray,
                          pos_prefix: str) -> pd.DataFrame:
    """The pairs of one furniture under the "correct so far" labelling (``conformity-ivar``,
    ``conformity-progress``): each negative (misassembled) state with a drawing at an
    azimuth drawn from ``views``, then as many positives cycling through ``views`` and
    ``correct`` in permutations, in this order from ``rng``."""
    n = len(neg_states)
    neg_views = views[rng.integers(0, len(views), n)]
    pos_views = np.tile(rng.permutation(views), -(-n // len(views)))[:n]
    pos_states = np.tile(rng.permutation(correct), -(-n // len(correct)))[:n]
    common = {"split": split, "furniture_id": f, "class": cls, "state_furniture_id": f,
              **_NO_DIFFICULTY}
    return pd.concat([
        pd.DataFrame({
            "pair_id": neg_pair_ids, **common, "view_id": neg_views, "state_id": neg_states,
            "label": np.zeros(n, np.int8), "negative_kind": "misassembled", "hard": neg_hard,
        }),
        pd.DataFrame({
            "pair_id": [f"{pos_prefix}/{k:05d}" for k in range(n)],
            **common, "view_id": pos_views, "state_id": pos_states,
            "label": np.ones(n, np.int8), "negative_kind": "positive", "hard": True,
        }),
    ], ignore_index=True)


#: Misassembled states per furniture and split in :class:`ConformityProgress`.
PROGRESS_NEGATIVES = 64


class ConformityProgress(Task):
    """Correct so far, or not, over every furniture of a split (module docstring)."""

    name = "conformity-progress"
    description = (
        "drawing + a state of the drawn furniture -> is it a correct assembly so far? "
        "Every furniture of the split, the dataset's states (the assembly task's reward model)"
    )

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        parts = self._progress_parts(data.states, split, self._views_by_furniture(data, split))
        return self._frame(parts, data, split)

    def _frame(self, parts: list[pd.DataFrame], data: BenchmarkData,
               split: str) -> pd.DataFrame:
        """The task's pairs from its per-furniture parts; refuses a split without any."""
        if not parts:
            raise DatasetError(f"{data.root}: task {self.name!r}: no furniture of split "
                               f"{split!r} with both correct and misassembled states")
        return pd.concat(parts, ignore_index=True)

    @staticmethod
    def _views_by_furniture(data: BenchmarkData, split: str) -> dict[str, np.ndarray]:
        """Each furniture's view ids of the split, by azimuth."""
        views = data.views[data.views["split"] == split]
        return {f: g.sort_values(["azimuth", "view_id"], kind="stable")["view_id"]
                .to_numpy(str) for f, g in views.groupby("furniture_id", sort=True)}

    @staticmethod
    def _progress_parts(states: pd.DataFrame, split: str,
                        by_furniture: dict[str, np.ndarray]) -> list[pd.DataFrame]:
        """Per furniture of the split, its pairs over ``states`` (the dataset's) with the
        views of :meth:`_views_by_furniture`."""
        st = states[states["split"] == split]
        parts = []
        for f, mine in st.groupby("furniture_id", sort=True):
            vw = by_furniture.get(f)
            neg = mine[mine["kind"] == "misassembled"].sort_values("state_id")
            correct = np.sort(mine.loc[mine["kind"] != "misassembled", "state_id"]
                              .to_numpy(str))
            if vw is None or not len(neg) or not len(correct):
                continue  # nothing to tell apart (or no drawing) for this furniture
            rng = rng_for("conformity-progress", split, f)
            if len(neg) > PROGRESS_NEGATIVES:
                keep = np.sort(rng.choice(len(neg), PROGRESS_NEGATIVES, replace=False))
                neg = neg.iloc[keep]
            sid = neg["state_id"].to_numpy(str)
            parts.append(_correct_so_far_pairs(
                f, mine["class"].iloc[0], split, rng, vw, correct, neg_states=sid,
                neg_pair_ids=[f"{f}/neg/{s}" for s in sid],
                neg_hard=(neg["n_placed"] == neg["n_parts"]).to_numpy(), pos_prefix=f"{f}/pos"))
        return parts


#: Misassembled decision states per furniture and split in :class:`ConformityDecisions`.
DECISION_NEGATIVES = 64


class ConformityDecisions(ConformityProgress):
    """``conformity-progress`` plus the attaches an agent chooses among (module docstring)."""

    name = "conformity-decisions"
    description = (
        "conformity-progress's pairs plus, per furniture, the successors of the states on "
        "random correct assemblies (the attaches a greedy agent ranks): correct so far?"
    )
    #: its decision states need the environment, hence the IKEA meshes
    needs_assets = True

    def extend(self, data: BenchmarkData) -> BenchmarkData:
        """The dataset with every furniture's decision states
        (:class:`benchmark.own_states.DecisionStatesData`), memoized."""
        # lazy: the environment (renderer, physics) only when this task's pairs are built
        from benchmark.own_states import DecisionStatesData

        if isinstance(data, DecisionStatesData):
            return data
        if "decision-states" not in data.memo:
            data.memo["decision-states"] = DecisionStatesData(
                data.root, assets=data.memo.get(ASSETS_MEMO))
        return data.memo["decision-states"]

    def pairs(self, data: BenchmarkData, split: str):
        return super().pairs(self.extend(data), split)

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        # the dataset's states as conformity-progress pairs them, then the decisions
        by_furniture = self._views_by_furniture(data, split)
        parts = self._progress_parts(data.table("states"), split, by_furniture)
        st = data.states.set_index("state_id")
        for f, ids in sorted(getattr(data, "decisions", {}).items()):
            vw = by_furniture.get(f)
            mine = st.loc[ids]
            if vw is None or (mine["split"] != split).any():
                continue
            neg = mine[mine["kind"] == "misassembled"].sort_index()
            correct = np.sort(mine.index[mine["kind"] != "misassembled"].to_numpy(str))
            if not len(neg) or not len(correct):
                continue
            rng = rng_for("conformity-decisions", split, f)
            if len(neg) > DECISION_NEGATIVES:
                neg = neg.iloc[np.sort(rng.choice(len(neg), DECISION_NEGATIVES, replace=False))]
            sid = neg.index.to_numpy(str)
            parts.append(_correct_so_far_pairs(
                f, mine["class"].iloc[0], split, rng, vw, correct, neg_states=sid,
                neg_pair_ids=[f"{f}/dec/neg/{s}" for s in sid],
                neg_hard=(neg["n_placed"] == neg["n_parts"]).to_numpy(),
                pos_prefix=f"{f}/dec/pos"))
        return self._frame(parts, data, split)


#: Drawing-swap negatives per furniture and split in :class:`ConformityReader`.
READER_NEGATIVES = 64


class ConformityReader(ConformityProgress):
    """``conformity-progress`` plus its correct states with another furniture's drawing
    (module docstring)."""

    name = "conformity-reader"
    description = (
        "conformity-progress's pairs plus, per furniture, correct states of two or more "
        "parts with the drawing of another furniture of the class at the same azimuth "
        "(negatives only a reader of the drawing scores): correct so far?"
    )

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        by_furniture = self._views_by_furniture(data, split)
        parts = self._progress_parts(data.states, split, by_furniture)
        views = data.views[data.views["split"] == split]
        az_of = dict(zip(views["view_id"], views["azimuth"].astype(int), strict=True))
        # by_furniture lists views by (azimuth, view id): an azimuth's last view wins
        view_at = {(g, az_of[v]): v for g, vs in by_furniture.items() for v in vs}
        by_class: dict[str, list[str]] = {}
        for p in parts:
            by_class.setdefault(p["class"].iloc[0], []).append(p["furniture_id"].iloc[0])
        placed = data.states.set_index("state_id")["n_placed"]
        out = list(parts)
        for p in parts:
            f, cls = p["furniture_id"].iloc[0], p["class"].iloc[0]
            others = np.array(sorted(g for g in by_class[cls] if g != f))
            # a lone part matches many drawings: only states of two or more parts
            pos = p[(p["label"] == 1) & (placed.loc[p["state_id"]].to_numpy() >= 2)]
            if not len(others) or not len(pos):
                continue
            rng = rng_for("conformity-reader", split, f)
            k = min(len(pos), READER_NEGATIVES)
            pick = pos.iloc[np.sort(rng.choice(len(pos), k, replace=False))]
            drawn = others[rng.integers(0, len(others), k)]
            # the other furniture's view at the positive's azimuth: only the drawing differs
            vid = [view_at.get((g, az_of[v])) or by_furniture[g][0]
                   for g, v in zip(drawn, pick["view_id"], strict=True)]
            out.append(pd.DataFrame({
                "pair_id": [f"{f}/read/{j:05d}" for j in range(k)], "split": split,
                "furniture_id": drawn, "class": cls, "state_furniture_id": f, **_NO_DIFFICULTY,
                "view_id": vid, "state_id": pick["state_id"].to_numpy(str),
                "label": np.zeros(k, np.int8), "negative_kind": "other_furniture",
                "hard": True,
            }))
        return self._frame(out, data, split)


#: Right and wrong successors kept per decision in :class:`ConformityRanking`.
RANKING_RIGHT = 3
RANKING_WRONG = 20
#: The infix of a :class:`ConformityRanking` pair id (``<F>/rank/<k:03d>/<state_id>``).
RANKING_INFIX = "/rank/"


def decision_of(pair_ids) -> np.ndarray:
    """The decision of each ``conformity-ranking`` pair: its id up to the last ``/``.

    Parameters
    ----------
    pair_ids : (n,) str

    Returns
    -------
    decisions : (n,) str
        ``<F>/rank/<k:03d>``: pairs of one decision share it.
    """
    ids = np.asarray(pair_ids, dtype=str)
    bad = np.char.find(ids, RANKING_INFIX) < 0
    if bad.any():
        raise DatasetError(f"pair {ids[bad][0]!r} belongs to no decision (conformity-ranking's "
                           "pairs have ids <furniture>/rank/<k>/<state id>)")
    return np.array([i.rsplit("/", 1)[0] for i in ids.tolist()], dtype=str)


class ConformityRanking(ConformityDecisions):
    """The successors of each decision on a random correct assembly (module docstring)."""

    name = "conformity-ranking"
    description = (
        "per step of a random correct assembly, the drawing with the successors an agent "
        "chooses among (right and wrong attaches; pairs grouped by decision): correct so far?"
    )

    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        by_furniture = self._views_by_furniture(data, split)
        st = data.states.set_index("state_id")
        azimuth = data.views.set_index("view_id")["azimuth"]
        front = np.asarray(view_azimuths("test"), np.int64)
        parts = []
        for f, groups in sorted(getattr(data, "decision_groups", {}).items()):
            vw = by_furniture.get(f)
            if vw is None or not groups or st.at[groups[0]["state"], "split"] != split:
                continue
            # the front views, where the environment draws its goal (all, where none is)
            at_front = np.isin(azimuth.loc[vw].to_numpy(np.int64), front)
            vw = vw[at_front] if at_front.any() else vw
            rng = rng_for("conformity-ranking", split, f)
            cls = st.at[groups[0]["state"], "class"]
            ids, views, labels = [], [], []
            for k, g in enumerate(groups):
                # equal geometry repeats a successor's id: each state once
                succ, first = np.unique(np.asarray(g["successors"], dtype=str),
                                        return_index=True)
                ok = np.asarray(g["right"], dtype=bool)[first]
                right, wrong = succ[ok], succ[~ok]
                if not len(right) or not len(wrong):
                    continue  # nothing to rank
                right = np.sort(rng.choice(right, min(RANKING_RIGHT, len(right)), replace=False))
                wrong = np.sort(rng.choice(wrong, min(RANKING_WRONG, len(wrong)), replace=False))
                view = vw[rng.integers(len(vw))]
                for sid, y in [(x, 1) for x in right] + [(x, 0) for x in wrong]:
                    ids.append(f"{f}{RANKING_INFIX}{k:03d}/{sid}")
                    views.append(view)
                    labels.append(y)
            if not ids:
                continue
            sid = [i.rsplit("/", 1)[1] for i in ids]
            y = np.asarray(labels, np.int8)
            parts.append(pd.DataFrame({
                "pair_id": ids, "split": split, "furniture_id": f, "class": cls,
                "view_id": views, "state_id": sid, "state_furniture_id": f, "label": y,
                "negative_kind": np.where(y == 1, "positive", "misassembled"),
                "hard": (y == 1) | (st.loc[sid, "n_placed"] == st.loc[sid, "n_parts"])
                .to_numpy(), **_NO_DIFFICULTY}))
        return self._frame(parts, data, split)


CONFORMITY = register_task(Conformity())
CONFORMITY_THESIS = register_task(ConformityThesis())
#: The thesis' reward-model data: Ivar's own states (``assembly-thesis`` trains on it).
CONFORMITY_IVAR = register_task(OwnStates("conformity-ivar", "chair_ivar_0668"))
#: The assembly task's reward-model data on unseen furniture.
CONFORMITY_PROGRESS = register_task(ConformityProgress())
#: The same with the attaches an agent chooses among (a reward model that ranks them).
CONFORMITY_DECISIONS = register_task(ConformityDecisions())
#: The same with negatives that differ from a positive in the drawing only.
CONFORMITY_READER = register_task(ConformityReader())
#: Each decision's successors, grouped (a reward model trained to rank them).
CONFORMITY_RANKING = register_task(ConformityRanking())
