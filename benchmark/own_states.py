"""States an agent meets, added to a built dataset for a reward model.

:class:`OwnStatesData` extends one furniture's states (``conformity-ivar``),
:class:`DecisionStatesData` every furniture's (``conformity-decisions``: the successors
of the states on a few random correct assemblies, :func:`decision_states`).

The thesis trained its reward model on Ivar's own states. The built dataset holds a
capped sample of them (version 1: 1001 of the 3268 Ivar states its enumeration found,
and that search was bounded by the option budget), and it misses states that decide
an episode: e.g. three parts placed correctly and the last back rail turned, the
state a greedy agent must reject at its last step. :class:`OwnStatesData` is the built
dataset with the furniture's states extended by :func:`reachable_states`, read from
the assembly environment (the same :class:`builder.space.AssemblySpace`, so equal
geometry has the dataset's state id):

- every successor of every *correct* state (every part placed so far where a part of
  its group belongs): each attach an agent can choose on the way to the complete
  furniture, right or wrong;
- the states visited by ``episodes`` random episodes (uniform valid actions, from
  ``rng_for("own-states-rollouts", furniture)``), which hold more misplaced parts than
  the dataset's two.

Extra states get clouds as the builder samples them (``sample_state`` with
``rng_for(version seed, state id, "points")``), drawings are the dataset's. A task
over the furniture's states (``conformity-ivar``) divides this pool like the
dataset's (:func:`benchmark.tasks.own_state_division`).

A model trained here is used as a reward that samples its *own* cloud of each state
(:class:`benchmark.rewards.Learned2D`), and the pool has few correct states (version 1:
15), each stored as one cloud. :meth:`ExtendedStatesData.resampled_clouds` draws fresh
clouds of every state the environment can pose (draw ``k`` from
``rng_for(version seed, state id, "points", "draw", k)``), so a model can learn the
state rather than one sample of it.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.data import BenchmarkData
from builder.errors import DatasetError
from builder.geometry import rng_for
from builder.pointcloud import sample_state
from builder.schema import N_POINTS

#: Random episodes whose states join the pool.
ROLLOUTS = 1000


def walker_env(f):
    """An environment to walk ``f``'s states in: graph observations only, sized to the
    furniture (generated furniture can exceed the default 16 parts); its reward, the
    cheap ``oracle3d``, goes unread."""
    # lazy: the environment (renderer, physics) only when states are collected
    from benchmark.envs import AssembleEnv

    return AssembleEnv(f, reward="oracle3d", observe=("graph",), max_parts=max(16, f.n_parts))


def reachable_states(f, *, episodes: int = ROLLOUTS) -> list:
    """States of furniture ``f`` an agent meets (see the module docstring), first seen first.

    Returns
    -------
    list of builder.states.AssemblyState
        Distinct by id; the seed-only start state included.
    """
    env = walker_env(f)
    found: dict[str, object] = {}

    def walk(path: list[int]) -> None:
        """Reset, take ``path`` (correct attaches), then note every successor; recurse."""
        env.reset(seed=0)
        for a in path:
            env.step(a)
        found.setdefault(env.state.id, env.state)
        valid = env.valid_actions()
        nxt = env.successors(valid)
        for a, s in zip(valid.tolist(), nxt, strict=True):
            if s.id in found:
                continue
            found[s.id] = s
            if s.kind != "misassembled":
                walk([*path, a])

    walk([])
    rng = rng_for("own-states-rollouts", f.id)
    for k in range(episodes):
        _, info = env.reset(seed=k)
        while True:
            valid = np.flatnonzero(info["action_mask"])
            if not len(valid):
                break
            _, _, term, trunc, info = env.step(int(rng.choice(valid)))
            found.setdefault(env.state.id, env.state)
            if term or trunc:
                break
    env.close()
    return list(found.values())


#: Random correct paths per furniture whose decisions :func:`decision_states` collects
#: (one path meets tens of misassembled successors per step, beyond the 64 a task keeps).
DECISION_PATHS = 1


def decision_walk(f, *, paths: int = DECISION_PATHS) -> tuple[list, list[dict]]:
    """The decisions of ``paths`` random correct assemblies of furniture ``f``.

    From the seed part, each step notes every successor of the current state (each
    attach an agent can choose there, right or wrong) and takes a correct one at random
    (``rng_for("decision-states", furniture)``), until the furniture is complete.
    Unlike :func:`reachable_states` it does not walk every correct state (their number
    grows with the orderings of the parts), so it costs a few seconds for any furniture.

    Returns
    -------
    states : list of builder.states.AssemblyState
        Distinct by id, first seen first; the seed-only start state included.
    decisions : list of dict
        One per step of every path, in order: ``state`` (the id of the state decided
        in), ``successors`` (the ids of its successors, one per valid attach in the
        environment's action order; equal geometry repeats an id) and ``right``
        (``bool`` per successor: correct so far). Greedy picks one of ``successors``.
    """
    env = walker_env(f)
    rng = rng_for("decision-states", f.id)
    found: dict[str, object] = {}
    decisions: list[dict] = []
    for _ in range(int(paths)):
        env.reset(seed=0)
        found.setdefault(env.state.id, env.state)
        while True:
            valid = env.valid_actions()
            nxt = env.successors(valid)
            for s in nxt:
                found.setdefault(s.id, s)
            ok = [s.kind != "misassembled" for s in nxt]
            decisions.append({"state": env.state.id, "successors": [s.id for s in nxt],
                              "right": ok})
            right = [a for a, good in zip(valid.tolist(), ok, strict=True) if good]
            if not right:
                break
            _, _, term, trunc, _ = env.step(right[int(rng.integers(len(right)))])
            if term or trunc:
                break
    env.close()
    return list(found.values()), decisions


def decision_states(f, *, paths: int = DECISION_PATHS) -> list:
    """The states of :func:`decision_walk`: every successor met along ``paths`` random
    correct assemblies of ``f``, distinct by id, first seen first, the start included."""
    return decision_walk(f, paths=paths)[0]


class ExtendedStatesData(BenchmarkData):
    """A built dataset whose states are extended by states the environment poses.

    The base of :class:`OwnStatesData` (one furniture) and :class:`DecisionStatesData`
    (every furniture): subclasses call :meth:`_extend` per furniture. Extra states get
    clouds as the builder samples them (``rng_for(version seed, state id, "points")``);
    :meth:`resampled_clouds` draws fresh ones of every posed state.
    """

    def __init__(self, root: str | Path, *, assets=None, cache_bytes: int = 1 << 30):
        super().__init__(root, cache_bytes=cache_bytes)
        self._seed = self.version_seed
        self._assets = assets
        self._furniture: dict = {}  # furniture id -> Furniture, loaded when first sampled
        self._posed: dict = {}  # state id -> AssemblyState, dataset ids included
        self._extra: dict = {}  # state id -> AssemblyState, not in the dataset
        self._extra_clouds: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def _extend(self, reached, known: set) -> None:
        """Add ``reached`` states (those not in ``known`` are new)."""
        for s in reached:
            self._posed[s.id] = s
            if s.id not in known:
                self._extra[s.id] = s

    @cached_property
    def states(self) -> pd.DataFrame:
        base = self.table("states")
        meta = base.groupby("furniture_id", sort=False)[["class", "split", "n_parts"]].first()
        rows = [{
            "state_id": s.id, "furniture_id": s.furniture,
            "class": meta.at[s.furniture, "class"], "split": meta.at[s.furniture, "split"],
            "label": s.label, "kind": s.kind, "n_placed": s.n_placed,
            "n_parts": meta.at[s.furniture, "n_parts"],
            "placed": np.asarray(s.placed, np.int32),
            "wrong": np.asarray(s.wrong, np.int32), "n_wrong": len(s.wrong),
            "error_families": np.asarray(s.errors, object), "usd_path": None,
            "usd_prim": None, "pointcloud_path": None, "pointcloud_row": -1,
        } for s in self._extra.values()]
        extra = pd.DataFrame(rows, columns=base.columns)
        return pd.concat([base, extra], ignore_index=True)

    @property
    def n_extra(self) -> int:
        """States added to the dataset's."""
        return len(self._extra)

    @property
    def n_posed(self) -> int:
        """States :meth:`resampled_clouds` draws afresh."""
        return len(self._posed)

    def _furniture_of(self, furniture_id: str):
        f = self._furniture.get(furniture_id)
        if f is None:
            # lazy: the environment's loader only when a cloud is drawn
            from benchmark.envs import load

            f = self._furniture[furniture_id] = load(furniture_id, self._assets, self._seed)
        return f

    def _sample(self, s, *key) -> tuple[np.ndarray, np.ndarray]:
        p, q = sample_state(self._furniture_of(s.furniture), s, N_POINTS,
                            rng=rng_for(self._seed, s.id, "points", *key))
        return np.asarray(p, np.float32), np.asarray(q, np.float32)

    def _cloud(self, state_id: str, cache: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """An extra state's stored cloud (the same draw every time), kept if ``cache``."""
        got = self._extra_clouds.get(state_id)
        if got is None:
            got = self._sample(self._extra[state_id])
            if cache:
                self._extra_clouds[state_id] = got
        return got

    def resampled_clouds(self, state_ids, draw: int) -> tuple[np.ndarray, np.ndarray]:
        """Fresh clouds of the states: draw ``draw`` (>= 1) of each posable state.

        A state the environment did not reach (a dataset state with two misplaced parts
        that no rollout met) keeps its stored cloud; every correct state and every
        successor of one is posable.

        Returns
        -------
        points : (len(state_ids), n, 3) float32
        normals : (len(state_ids), n, 3) float32
        """
        if int(draw) < 1:
            raise ValueError(f"draw must be >= 1 (0 is the stored cloud), got {draw}")
        ids = list(state_ids)
        pts = np.empty((len(ids), N_POINTS, 3), np.float32)
        nrm = np.empty_like(pts)
        # only the states it cannot pose are read (a reader call per epoch otherwise)
        stored = [i for i, sid in enumerate(ids) if sid not in self._posed]
        if stored:
            pts[stored], nrm[stored] = self.clouds([ids[i] for i in stored], normals=True,
                                                   cache=False)
        for i, sid in enumerate(ids):
            s = self._posed.get(sid)
            if s is not None:
                pts[i], nrm[i] = self._sample(s, "draw", int(draw))
        return pts, nrm

    def clouds(self, state_ids, *, normals: bool = False, cache: bool = True):
        ids = list(state_ids)
        extra = [i for i, s in enumerate(ids) if s in self._extra]
        if not extra:
            return super().clouds(ids, normals=normals, cache=cache)
        rest = [i for i, s in enumerate(ids) if s not in self._extra]
        pts = np.empty((len(ids), N_POINTS, 3), np.float32)
        nrm = np.empty_like(pts) if normals else None
        if rest:
            p, q = super().clouds([ids[i] for i in rest], normals=normals, cache=cache)
            pts[rest] = p
            if normals:
                nrm[rest] = q
        for i in extra:
            p, q = self._cloud(ids[i], cache)
            pts[i] = p
            if normals:
                nrm[i] = q
        return pts, nrm


class OwnStatesData(ExtendedStatesData):
    """A built dataset whose states of ``furniture_id`` are extended by :func:`reachable_states`.

    Parameters
    ----------
    root : path
        The built dataset (its drawings, tables and clouds are used as they are).
    furniture_id : str
        Must be in the dataset.
    assets : path, optional
        IKEA assets (``--assets`` / ``$ASSEMBLY2D_ASSETS``).
    episodes : int
        Random episodes of :func:`reachable_states`.
    """

    def __init__(self, root: str | Path, furniture_id: str, *, assets=None,
                 episodes: int = ROLLOUTS, cache_bytes: int = 1 << 30):
        super().__init__(root, assets=assets, cache_bytes=cache_bytes)
        # lazy: the environment (renderer, physics) only when states are collected
        from benchmark.envs import load

        base = self.table("states")
        mine = base[base["furniture_id"] == furniture_id]
        if mine.empty:
            raise DatasetError(f"{self.root}: no states of {furniture_id!r} to extend")
        self.furniture_id = furniture_id
        self.episodes = int(episodes)
        self._f = self._furniture[furniture_id] = load(furniture_id, assets, self._seed)
        self._extend(reachable_states(self._f, episodes=episodes), set(mine["state_id"]))

    def describe(self) -> dict:
        return {**super().describe(), "states_extended": {
            "furniture_id": self.furniture_id, "added": self.n_extra,
            "source": "benchmark.own_states.reachable_states", "episodes": self.episodes,
            "resampled": self.n_posed}}


def _walk(job: tuple) -> list:
    """:func:`decision_states` of one furniture id (a worker's task)."""
    # lazy: the environment (renderer, physics) only when states are collected
    from benchmark.envs import load

    furniture_id, assets, paths, seed = job
    return decision_walk(load(furniture_id, assets, seed), paths=paths)


class DecisionStatesData(ExtendedStatesData):
    """A built dataset whose every furniture's states are extended by :func:`decision_states`.

    Parameters
    ----------
    root : path
        The built dataset.
    assets : path, optional
        IKEA assets (``--assets`` / ``$ASSEMBLY2D_ASSETS``); generated furniture needs none.
    paths : int
        Random correct paths per furniture.
    workers : int, optional
        Processes that walk the furniture (default: the CPU count, at most 8; 1: this
        process). Each furniture's walk is seeded by its id, so the states do not depend
        on the number. They are spawned: a script that builds this object with more than
        one worker must guard its entry point (``if __name__ == "__main__":``), as for
        torch's DataLoader workers.
    """

    def __init__(self, root: str | Path, *, assets=None, paths: int = DECISION_PATHS,
                 workers: int | None = None, cache_bytes: int = 1 << 30):
        super().__init__(root, assets=assets, cache_bytes=cache_bytes)
        # lazy: process pools and progress bars only when states are collected
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor

        from benchmark.progress import track

        base = self.table("states")
        known = set(base["state_id"])
        self.paths = int(paths)
        #: furniture id -> the ids of its decision states, first met first
        self.decisions: dict[str, list[str]] = {}
        #: furniture id -> its decisions (:func:`decision_walk`'s), in order
        self.decision_groups: dict[str, list[dict]] = {}
        ids = sorted(base["furniture_id"].unique())
        # procedural furniture as the build generated them (its version seed): the same
        # id names other furniture under another seed, whose states would not match
        # the build's drawings
        jobs = [(fid, None if assets is None else str(assets), self.paths, self._seed)
                for fid in ids]
        n = min(len(ids), workers or min(8, os.cpu_count() or 1))
        if n <= 1:
            walks = map(_walk, jobs)
            pool = None
        else:  # spawn: no forked copy of a parent's torch threads
            pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"))
            walks = pool.map(_walk, jobs, chunksize=4)
        try:
            for fid, (reached, groups) in track(zip(ids, walks, strict=True),
                                                "decision states", len(ids)):
                self._extend(reached, known)
                self.decisions[fid] = [s.id for s in reached]
                self.decision_groups[fid] = groups
        finally:
            if pool is not None:
                pool.shutdown(cancel_futures=True)

    def describe(self) -> dict:
        return {**super().describe(), "states_extended": {
            "furniture": len(self.decisions), "added": self.n_extra,
            "source": "benchmark.own_states.decision_states", "paths": self.paths,
            "resampled": self.n_posed}}
