"""One furniture's own states for a reward model: the built dataset's plus those an agent meets.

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
15), each stored as one cloud. :meth:`OwnStatesData.resampled_clouds` draws fresh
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


def reachable_states(f, *, episodes: int = ROLLOUTS) -> list:
    """States of furniture ``f`` an agent meets (see the module docstring), first seen first.

    Returns
    -------
    list of builder.states.AssemblyState
        Distinct by id; the seed-only start state included.
    """
    # lazy: the environment (renderer, physics) only when states are collected
    from benchmark.envs import AssembleEnv

    env = AssembleEnv(f, reward="oracle3d", observe=("graph",))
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


class OwnStatesData(BenchmarkData):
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
        super().__init__(root, cache_bytes=cache_bytes)
        # lazy: the environment (renderer, physics) only when states are collected
        from benchmark.envs import load

        base = self.table("states")
        mine = base[base["furniture_id"] == furniture_id]
        if mine.empty:
            raise DatasetError(f"{self.root}: no states of {furniture_id!r} to extend")
        self.furniture_id = furniture_id
        self.episodes = int(episodes)
        self._f = load(furniture_id, assets)
        known = set(mine["state_id"])
        reached = reachable_states(self._f, episodes=episodes)
        # every state the environment can pose (dataset ids included): resampled clouds
        self._posed = {s.id: s for s in reached}
        self._extra = {s.id: s for s in reached if s.id not in known}
        self._split = mine["split"].iloc[0]
        self._cls = mine["class"].iloc[0]
        self._seed = int(self.info.get("config", {}).get("seed", 0))
        self._extra_clouds: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    @cached_property
    def states(self) -> pd.DataFrame:
        base = self.table("states")
        n = self._f.n_parts
        rows = [{
            "state_id": s.id, "furniture_id": self.furniture_id, "class": self._cls,
            "split": self._split, "label": s.label, "kind": s.kind, "n_placed": s.n_placed,
            "n_parts": n, "placed": np.asarray(s.placed, np.int32),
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

    def describe(self) -> dict:
        return {**super().describe(), "states_extended": {
            "furniture_id": self.furniture_id, "added": self.n_extra,
            "source": "benchmark.own_states.reachable_states", "episodes": self.episodes,
            "resampled": self.n_posed}}

    def _cloud(self, state_id: str) -> tuple[np.ndarray, np.ndarray]:
        got = self._extra_clouds.get(state_id)
        if got is None:
            got = sample_state(self._f, self._extra[state_id], rng=rng_for(
                self._seed, state_id, "points"))
            got = (np.asarray(got[0], np.float32), np.asarray(got[1], np.float32))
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
                pts[i], nrm[i] = sample_state(self._f, s, N_POINTS, rng=rng_for(
                    self._seed, sid, "points", "draw", int(draw)))
        return pts, nrm

    @property
    def n_posed(self) -> int:
        """States :meth:`resampled_clouds` draws afresh."""
        return len(self._posed)

    def clouds(self, state_ids, *, normals: bool = False, cache: bool = True):
        ids = list(state_ids)
        extra = [i for i, s in enumerate(ids) if s in self._extra]
        if not extra:
            return super().clouds(ids, normals=normals, cache=cache)
        rest = [i for i, s in enumerate(ids) if s not in self._extra]
        pts = np.empty((len(ids), *self._cloud(ids[extra[0]])[0].shape), np.float32)
        nrm = np.empty_like(pts) if normals else None
        if rest:
            p, q = super().clouds([ids[i] for i in rest], normals=normals, cache=cache)
            pts[rest] = p
            if normals:
                nrm[rest] = q
        for i in extra:
            p, q = self._cloud(ids[i])
            pts[i] = p
            if normals:
                nrm[i] = q
        return pts, nrm
