"""Reward providers of the assembly environment: ``oracle3d``, ``learned2d``, ``redraw2d``.

A provider scores an assembly state (:class:`builder.states.AssemblyState`) with a
*potential* ``phi(s)``; the environment's reward for a valid step ``s -> s'`` is::

    r = phi(s') - phi(s)  +  bonus * phi(s') * [every part of s' is placed]

so an episode's return telescopes to ``phi(s_T) - phi(s_0)`` plus the completion
bonus. Potentials are functions of the state's geometry only (each provider samples
its own clouds from stable keys), so they are cached per state and a policy can
evaluate candidate actions without side effects (:meth:`AssembleEnv.peek`).

``oracle3d`` (AssembleRL: Aslan et al. 2022, incompleteness and incorrectness)
    Each part group's representative surface is sampled once (``n_points`` in all,
    by area, from ``rng_for("oracle3d", furniture, group)``); the *target* cloud is
    those samples at every part's assembled pose, the *current* cloud the same
    samples at the placed parts' current poses, all in the complete furniture's
    normalized frame (longest side 0.5). The current cloud is aligned to the target
    with ICP (open3d ``registration_icp``, point-to-point, from the identity,
    correspondences within ``icp_radius``), then, with ``|T|`` the target size::

        covered     = target points that are the nearest neighbour, within tau, of a
                      current point of the same part group
        incorrect   = current points with no target point of their group within tau
        incompleteness = 1 - covered / |T|
        incorrectness  = incorrect / |T|
        phi            = (1 - incompleteness) - incorrectness      in [-1, 1]

    A correctly placed part reproduces its own target points exactly (the same
    samples at the same pose; an interchangeable part in a sibling's slot too, as
    samples are per group), so ``tau`` is tight (``1e-3``, 0.2 % of the furniture)
    and a correct attach raises ``phi`` by the part's area share while a wrong one
    lowers it by about as much. Clouds sampled afresh per state would need ``tau``
    above the sample spacing (~0.02), where near-symmetric wrong placements (a rail
    turned 180 deg) pass as correct. Matching within the part group (``part_aware``)
    keeps mirror-image parts apart (a left leg in the right leg's place is wrong);
    AssembleRL's plain cloud comparison is ``part_aware=False``.

``learned2d`` (the thesis' reward)
    ``phi(s)`` is a conformity model's score in [0, 1] of the state's point cloud
    (``n_points`` sampled by :func:`builder.pointcloud.sample_state` from
    ``rng_for("learned2d", furniture, state key)``) against the goal drawing, through
    the benchmark's :class:`benchmark.interfaces.Baseline` interface (``predict`` on a pair
    set of one drawing and the clouds). Any registered conformity baseline works
    (``model="silhouette"`` is training-free); one that trains needs ``checkpoint``
    (e.g. ``assemblerl2d`` with the ``model.pt`` an ``evaluate`` run saved).
    ``draws = k > 1`` scores ``k`` clouds of each state (draw ``j >= 1`` from
    ``rng_for("learned2d", furniture, state key, j)``) and averages their logits: a
    reward ranks the successors of one state, which on Ivar can differ by less than
    two 2048-point draws of the same state do (docs/benchmark.md, Assembly), so a
    model's verdict on one draw is partly the draw's. It costs ``k`` scorings a state;
    a denser cloud (``n_points``) is the cheaper way to a quieter draw.
    ``potential="logit"``: ``phi`` is the (mean) logit instead of the score.
    ``view="goal"``: the model is offered the goal drawing's own azimuth as its only
    view (the environment's camera, which it knows) instead of searching the split's
    azimuths as in the conformity tasks, where a drawing's view is unknown.

``redraw2d`` (a privileged 2D reference)
    The state drawn by the goal's own renderer and camera, from its meshes, and its
    lines compared with the goal's (:class:`Redraw2D`): what the drawing can tell of a
    state, the reference a ``learned2d`` reward is measured against.

The module holds the three providers (one concept: what the environment's reward can
be), which is why it runs past 600 lines.
"""

from __future__ import annotations

import abc
import inspect
from collections import OrderedDict
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from benchmark.data import PairSet
from benchmark.interfaces import Baseline
from benchmark.registry import get_baseline
from builder import difficulty, geometry, sample
from builder.camera import view_azimuths
from builder.difficulty import TOL_PX
from builder.errors import ConfigError, SeedMismatchError, UnknownNameError
from builder.pointcloud import sample_state
from builder.render import render_furniture

#: Potentials kept per provider (states are small keys; clouds are not kept).
CACHE_STATES = 200_000
#: ``Learned2D``'s default score floor: logits within about ±20.7.
SCORE_FLOOR = 1e-9


class RewardProvider(abc.ABC):
    """Scores assembly states; the environment turns scores into rewards.

    Parameters
    ----------
    furniture : builder.furniture.Furniture
    goal : (h, w) uint8
        The goal drawing (the environment's manual view).
    goal_azimuth : float, optional
        The azimuth (degrees) of the goal drawing's camera, where the environment
        knows it (:class:`benchmark.envs.AssembleEnv` draws its goal at its own
        ``goal_azimuth``).
    bonus : float
        Completion bonus factor (see the module docstring).
    """

    name: str = ""

    def __init__(self, furniture, *, goal: np.ndarray | None = None,
                 goal_azimuth: float | None = None, bonus: float = 1.0):
        self.furniture = furniture
        self.goal = goal
        self.goal_azimuth = None if goal_azimuth is None else float(goal_azimuth)
        self.bonus = float(bonus)
        self._cache: OrderedDict = OrderedDict()

    @abc.abstractmethod
    def _score(self, states: Sequence) -> list[tuple[float, dict]]:
        """``(phi, terms)`` of each state (uncached)."""

    def scores(self, states: Sequence) -> list[tuple[float, dict]]:
        """``(phi, terms)`` of each state, cached by ``state.key``; ``terms`` explain phi."""
        out: list = [None] * len(states)
        todo = []
        for i, s in enumerate(states):
            hit = self._cache.get(s.key)
            if hit is None:
                todo.append(i)
            else:
                self._cache.move_to_end(s.key)
                out[i] = hit
        if todo:
            fresh = self._score([states[i] for i in todo])
            for i, v in zip(todo, fresh, strict=True):
                out[i] = v
                self._cache[states[i].key] = v
            while len(self._cache) > CACHE_STATES:
                self._cache.popitem(last=False)
        return out

    def potential(self, state) -> float:
        return self.scores([state])[0][0]

    def reward(self, phi_before: float, phi_after: float, complete: bool) -> float:
        """The reward of a valid step from potentials (``complete``: every part placed)."""
        return float(phi_after - phi_before + (self.bonus * phi_after if complete else 0.0))

    def config(self) -> dict:
        return {"name": self.name, "bonus": self.bonus}


class _PerState(RewardProvider):
    """A provider that measures one state at a time: :meth:`measures` gives ``phi`` and
    the terms that explain it."""

    @abc.abstractmethod
    def measures(self, state) -> dict:
        """``{"phi": float, ...terms}`` of one state (uncached)."""

    def _score(self, states):
        return [(float(m["phi"]), m) for m in map(self.measures, states)]


# ------------------------------------------------------------------------ oracle3d
class Oracle3D(_PerState):
    """ICP-aligned incompleteness and incorrectness against the target cloud.

    Parameters
    ----------
    n_points : int
        Target cloud size (split over part groups by area, at least 8 per group).
    tau : float
        Match distance, normalized units (the furniture's longest side is 0.5).
    icp_radius : float
        ICP correspondence distance, normalized units.
    icp_iterations : int
    part_aware : bool
        Match points only within their part group.
    """

    name = "oracle3d"

    def __init__(
        self,
        furniture,
        *,
        goal=None,
        goal_azimuth: float | None = None,
        bonus: float = 1.0,
        n_points: int = 2048,
        tau: float = 1e-3,
        icp_radius: float = 0.01,
        icp_iterations: int = 30,
        part_aware: bool = True,
    ):
        super().__init__(furniture, goal=goal, goal_azimuth=goal_azimuth, bonus=bonus)

        if n_points < 16 or not tau > 0 or not icp_radius >= 0:
            raise ConfigError(
                f"oracle3d: need n_points >= 16, tau > 0, icp_radius >= 0 "
                f"(got {n_points}, {tau}, {icp_radius})"
            )
        f = furniture
        self.n_points, self.tau = int(n_points), float(tau)
        self.icp_radius, self.icp_iterations = float(icp_radius), int(icp_iterations)
        self.part_aware = bool(part_aware)
        total = sum(p.area for p in f.parts)
        self.group_of = [int(g) for g in f.group_of]
        self.to_rep_inv = [geometry.invert(m) for m in f.to_rep]
        # per group: the representative's samples, in its own frame
        self.samples = []
        for g, members in enumerate(f.groups):
            rep = f.parts[members[0]]
            n = max(8, round(self.n_points * rep.area / total))
            pts, _ = sample.sample_surface(
                rep.vertices, rep.faces, n, geometry.rng_for("oracle3d", f.id, g)
            )
            self.samples.append(pts)
        target, labels = self._cloud([(p.index, p.target) for p in f.parts])
        self.target, self.labels = target, labels
        self.n_target = len(target)
        # one tree per part group (part-aware) or one for the whole target
        self.trees: dict[int, object] = {}
        if self.part_aware:
            for g in range(len(f.groups)):
                self.trees[g] = cKDTree(target[labels == g])
        else:
            self.trees[-1] = cKDTree(target)
        # lazy: open3d is heavy; only this step needs it
        import open3d as o3d

        self._o3d = o3d
        self._target_pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target))

    def _cloud(self, parts_poses) -> tuple[np.ndarray, np.ndarray]:
        """Group samples at part poses: ``(m, 3) float64`` normalized points, ``(m,)`` groups."""
        norm = self.furniture.normalization
        pts, labels = [], []
        for part, pose in parts_poses:
            g = self.group_of[part]
            rep_pose = norm @ np.asarray(pose, dtype=np.float64) @ self.to_rep_inv[part]
            pts.append(geometry.transform_points(rep_pose, self.samples[g]))
            labels.append(np.full(len(self.samples[g]), g, dtype=np.int64))
        return np.concatenate(pts), np.concatenate(labels)

    def align(self, points: np.ndarray) -> np.ndarray:
        """``(4, 4)`` ICP transform taking ``points`` (``(m, 3) float64``) onto the target."""
        if self.icp_radius == 0 or self.icp_iterations == 0:
            return np.eye(4)
        o3d = self._o3d
        reg = o3d.pipelines.registration
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        result = reg.registration_icp(
            src,
            self._target_pcd,
            self.icp_radius,
            np.eye(4),
            reg.TransformationEstimationPointToPoint(),
            reg.ICPConvergenceCriteria(max_iteration=self.icp_iterations),
        )
        return np.asarray(result.transformation)

    def measures(self, state) -> dict:
        """Incompleteness, incorrectness and ``phi`` of one state (uncached)."""
        current, labels = self._cloud(zip(state.placed, state.poses, strict=True))
        transform = self.align(current)
        current = geometry.transform_points(transform, current)
        covered = 0
        incorrect = 0
        for g, tree in self.trees.items():
            mine = current[labels == g] if self.part_aware else current
            if not len(mine):
                continue
            d, nearest = tree.query(mine, distance_upper_bound=self.tau)
            hit = d <= self.tau
            incorrect += int((~hit).sum())
            covered += len(np.unique(nearest[hit]))
        incompleteness = 1.0 - covered / self.n_target
        incorrectness = incorrect / self.n_target
        return {
            "phi": (1.0 - incompleteness) - incorrectness,
            "incompleteness": incompleteness,
            "incorrectness": incorrectness,
            "icp_shift": float(np.linalg.norm(transform[:3, 3])),
        }

    def config(self) -> dict:
        return {
            **super().config(),
            "n_points": self.n_target,
            "tau": self.tau,
            "icp_radius": self.icp_radius,
            "icp_iterations": self.icp_iterations,
            "part_aware": self.part_aware,
        }


# ----------------------------------------------------------------------- learned2d
class _EnvData:
    """An in-memory stand-in for :class:`benchmark.data.BenchmarkData`: one drawing and
    the clouds of the states asked about, enough for a baseline's ``predict``; its
    split's azimuths are the split's views, or ``azimuths`` where given."""

    def __init__(self, furniture_id: str, drawing: np.ndarray, split: str,
                 azimuths: Sequence[int] | None = None):

        self.root = Path(f"<assembly env {furniture_id}>")
        self.info = {"name": "assembly2d-env", "version": "0", "fingerprint": furniture_id}
        self.name, self.version, self.fingerprint = "assembly2d-env", "0", furniture_id
        self.memo: dict = {}
        self._drawing = np.ascontiguousarray(drawing, dtype=np.uint8)
        self._azimuths = np.asarray(view_azimuths(split) if azimuths is None else azimuths,
                                    dtype=np.int64)
        self._points: dict[str, np.ndarray] = {}
        self._normals: dict[str, np.ndarray] = {}

    def describe(self) -> dict:
        return {"name": self.name, "version": self.version, "fingerprint": self.fingerprint,
                "path": str(self.root)}

    def azimuths(self, split: str) -> np.ndarray:
        return self._azimuths

    def image(self, view_id: str) -> np.ndarray:
        return self._drawing

    def put(self, state_id: str, points: np.ndarray, normals: np.ndarray) -> None:
        self._points[state_id] = points
        self._normals[state_id] = normals

    def drop(self, state_ids) -> None:
        for s in state_ids:
            self._points.pop(s, None)
            self._normals.pop(s, None)

    def clouds(self, state_ids, *, normals: bool = False, cache: bool = True):
        ids = list(state_ids)
        pts = np.stack([self._points[s] for s in ids])
        nrm = np.stack([self._normals[s] for s in ids]) if normals else None
        return pts, nrm


class Learned2D(RewardProvider):
    """A conformity model's score of the state's cloud against the goal drawing.

    Parameters
    ----------
    model : str
        A registered conformity baseline (``silhouette``, ``bias-probe``, ...).
    checkpoint : path, optional
        Weights for a baseline that trains: given as its ``checkpoint`` option (the
        baselines' convention: ``fit`` then loads instead of training), else read by
        its ``load(path)``.
    split : str
        Split whose view azimuths the model may search (the drawing's split).
    view : ``"search"`` or ``"goal"``
        ``"search"``: the model searches the split's azimuths for the drawing's view, as
        in the conformity tasks, where the view is unknown. ``"goal"``: it scores the
        cloud at the goal drawing's own azimuth only (``goal_azimuth``, which the
        environment knows: it draws the goal with its own camera), a fraction of the
        cost (one projection instead of the search's ~25 at ``coarse_step=6``).
    n_points : int
        Cloud size given to the model (the dataset's 2048).
    seed : int
        Passed to the baseline.
    device : str
    options : dict of str, optional
        Further options of the baseline (e.g. viewmatch's ``azimuth_step``).
    draws : int
        Clouds scored per state; the potential is the sigmoid of their mean logit
        (scores clipped to ``[score_floor, 1 - score_floor]``). 1: the score of one
        cloud, as is.
    potential : ``"score"`` or ``"logit"``
        ``phi`` is the score in [0, 1] (the thesis') or its logit (the mean logit of
        the draws, in about [-20.7, 20.7]). The ranking of states is the same, so a
        greedy policy acts the same; a model that saturates near 1 for right and wrong
        states alike leaves step rewards of 1e-4 under ``"score"``, which the logit
        spreads to the model's own margins (what PPO's returns can see).
    score_floor : float
        Scores are clipped to ``[score_floor, 1 - score_floor]`` before a logit is
        taken (in ``(0, 0.5)``; default ``1e-9``: logits within about ±20.7). Below
        float64's resolution near 1 the upper bound is the largest float below 1
        (logits up to about 36.7): a smaller floor keeps the model's own margins of
        states it rejects outright, which the default floor makes one flat value (at
        ``view="goal"`` three in four wrong successors on Ivar).
    """

    name = "learned2d"

    def __init__(
        self,
        furniture,
        *,
        goal=None,
        goal_azimuth: float | None = None,
        bonus: float = 1.0,
        model: str = "silhouette",
        checkpoint: str | Path | None = None,
        split: str = "test",
        view: str = "search",
        n_points: int = 2048,
        seed: int = 0,
        device: str = "cpu",
        options: dict | None = None,
        draws: int = 1,
        potential: str = "score",
        score_floor: float = SCORE_FLOOR,
    ):
        super().__init__(furniture, goal=goal, goal_azimuth=goal_azimuth, bonus=bonus)

        if goal is None:
            raise ConfigError("learned2d needs the goal drawing")
        if view not in ("search", "goal"):
            raise ConfigError(f"learned2d: view must be 'search' or 'goal', got {view!r}")
        self.view = view
        azimuths = None
        if view == "goal":
            a = self.goal_azimuth
            if a is None or a != round(a) or int(a) % 360 not in view_azimuths(split):
                raise ConfigError(
                    f"learned2d: view='goal' needs the goal drawing's azimuth, a whole "
                    f"degree among the {split!r} split's views (got {a!r})")
            azimuths = [int(a) % 360]
        if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 1:
            raise ConfigError(f"learned2d: draws must be an integer >= 1, got {draws!r}")
        self.draws = int(draws)
        if potential not in ("score", "logit"):
            raise ConfigError(f"learned2d: potential must be 'score' or 'logit', got {potential!r}")
        self.potential = potential
        floor = float(score_floor) if isinstance(score_floor, (int, float, np.floating)) \
            and not isinstance(score_floor, bool) else float("nan")
        if not 0.0 < floor < 0.5:
            raise ConfigError(f"learned2d: score_floor must be in (0, 0.5), got {score_floor!r}")
        self.score_floor = floor
        # 1 - floor rounds to 1.0 for floors below float64's spacing there: the logit of 1
        # is infinite, so the upper bound is then the largest float below 1
        self._score_ceiling = min(1.0 - floor, float(np.nextafter(1.0, 0.0)))
        cls = get_baseline(model)
        if not (isinstance(cls, type) and issubclass(cls, Baseline)):
            raise ConfigError(f"learned2d: {model!r} is not a conformity baseline")
        self.model_name = model
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        self.split = split
        self.n_points = int(n_points)
        self.data = _EnvData(furniture.id, goal, split, azimuths)
        self._frames: dict[int, pd.DataFrame] = {}  # pair-frame templates by size
        if checkpoint is not None and not Path(checkpoint).is_file():
            raise ConfigError(f"learned2d: checkpoint {checkpoint}: no such file")
        declared = "checkpoint" in getattr(cls, "options", {})
        extra = {str(k): str(v) for k, v in (options or {}).items()}
        self.options = extra
        if checkpoint is not None and declared:
            # the baselines' convention: fit() with a checkpoint option loads it, no training
            self.model = cls(seed=seed, device=device,
                             options={**extra, "checkpoint": str(checkpoint)})
            try:
                self.model.fit(self._pairs([]))
            except SeedMismatchError as e:
                # the model's own message names --seeds; a reward's seed is --reward-seed
                raise ConfigError(
                    f"--reward-checkpoint {checkpoint}: trained with seed {e.trained_seed}; "
                    f"pass --reward-seed {e.trained_seed} (the reward's seed, by default "
                    f"each run's --seeds value)") from None
        elif checkpoint is not None and hasattr(cls, "load"):
            self.model = cls(seed=seed, device=device, options=extra or None)
            self.model.load(checkpoint)
        elif checkpoint is not None:
            raise ConfigError(f"learned2d: baseline {model!r} takes no checkpoint")
        elif cls.trains:
            raise ConfigError(f"learned2d: baseline {model!r} trains; pass a checkpoint "
                              "(reward_kwargs={'checkpoint': PATH}, --reward-checkpoint), or "
                              "run a task that says what to train it on "
                              "(benchmark.assembly_tasks.train_reward)")
        else:
            self.model = cls(seed=seed, device=device, options=extra or None)

    def _pairs(self, state_ids: list[str]):
        """A pair set of the goal drawing with each state's cloud, in the given order."""

        f, n = self.furniture, len(state_ids)
        # every column but the states' is the same for a given size: building a frame
        # from scalars costs more than the rest of a one-state reward call but the model
        base = self._frames.get(n)
        if base is None:
            base = pd.DataFrame({
                "pair_id": [f"{k:06d}" for k in range(n)],  # keeps the states' order
                "split": self.split, "furniture_id": f.id, "class": f.cls, "view_id": "goal",
                "state_id": "", "state_furniture_id": f.id,
                "label": np.zeros(n, np.int8), "negative_kind": "incomplete", "hard": False,
            })
            if len(self._frames) >= 64:
                self._frames.clear()
            self._frames[n] = base
        frame = base.copy()
        frame["state_id"] = list(state_ids)
        return PairSet(self.data, frame, task="assembly", split=self.split)

    def _score_draws(self, states) -> np.ndarray:
        """``(draws, len(states)) float64`` scores of each draw of the states' clouds
        (draw 0: ``rng_for("learned2d", furniture, state key)``; ``j >= 1``: that key and
        ``j``), by one ``predict`` of all draws."""
        f = self.furniture
        ids = []
        for j in range(self.draws):
            for s in states:
                key = ("learned2d", f.id, s.key) + ((j,) if j else ())
                pts, nrm = sample_state(f, s, self.n_points, geometry.rng_for(*key))
                # a draw is a cloud of its own: a baseline that memoizes by state id
                # (cloud statistics) must not take one draw's for another's
                sid = s.id if j == 0 else f"{s.id}~draw{j}"
                self.data.put(sid, pts, nrm)
                ids.append(sid)
        scores = np.asarray(self.model.predict(self._pairs(ids)), dtype=np.float64).reshape(-1)
        self.data.drop(ids)
        if scores.shape != (len(ids),) or not np.isfinite(scores).all():
            raise ConfigError(f"learned2d: {self.model_name!r} returned bad scores {scores!r}")
        return scores.reshape(self.draws, len(states))

    def _score(self, states):
        scores = self._score_draws(states)
        if self.draws == 1 and self.potential == "score":
            return [(float(v), {"score": float(v)}) for v in scores[0]]
        p = np.clip(scores, self.score_floor, self._score_ceiling)
        logits = (np.log(p) - np.log1p(-p)).sum(axis=0) / self.draws  # mean over draws
        scores = 1.0 / (1.0 + np.exp(-logits))
        extra = {"draws": self.draws} if self.draws > 1 else {}
        if self.potential == "logit":
            return [(float(z), {"score": float(v), "logit": float(z), **extra})
                    for v, z in zip(scores, logits, strict=True)]
        return [(float(v), {"score": float(v), **extra}) for v in scores]

    def config(self) -> dict:
        return {**super().config(), "model": self.model_name, "checkpoint": self.checkpoint,
                "split": self.split, "n_points": self.n_points, "options": self.options,
                "draws": self.draws, "potential": self.potential,
                **({"view": "goal", "goal_azimuth": self.goal_azimuth}
                   if self.view == "goal" else {}),
                **({"score_floor": self.score_floor} if self.score_floor != SCORE_FLOOR else {})}


# ------------------------------------------------------------------------ redraw2d
class Redraw2D(_PerState):
    """A privileged 2D reference: the state redrawn like the goal, its lines against the goal's.

    It reads more than the drawing and a cloud: the state's part meshes and poses, which
    the environment holds. The state is drawn by the goal's own renderer and camera
    (:func:`builder.render.render_furniture` at ``goal_azimuth``, the goal's size), and
    every line pixel of that drawing is scored by its distance to the goal's nearest line
    pixel (the masks of :class:`builder.difficulty.Drawing`, as line F1 takes them)::

        distance = mean over the state's line pixels of that distance, in goal pixels
        recall   = share of the goal's line pixels within ``tol`` px of the state's lines
        phi      = recall_weight * recall - distance

    A correct partial state is a part of the goal's picture, so its lines mostly lie on
    the goal's; a wrong attach draws lines where the goal has none. What strays in a
    correct state is what the complete furniture hides: a table's column drawn before
    its top covers it. ``recall`` credits progress, as ``oracle3d``'s coverage does
    (the complete furniture scores ``phi = recall_weight``); on validation furniture
    weights 0 to 8 won the same decisions (docs/benchmark.md, Assembly, "Tenth round").
    It is what the drawing can tell of a state when read by redrawing, the reference a
    ``learned2d`` reward is measured against, not a competitor: it needs the meshes,
    which a reward of the drawing and a cloud does not have. A state with no line pixel
    in view has ``distance`` 0.

    Parameters
    ----------
    recall_weight : float
        Weight of ``recall`` in ``phi`` (>= 0).
    tol : float
        Pixels within which a goal line pixel counts as drawn, for ``recall`` (> 0).
    """

    name = "redraw2d"

    def __init__(self, furniture, *, goal=None, goal_azimuth: float | None = None,
                 bonus: float = 1.0, recall_weight: float = 1.0, tol: float = TOL_PX):
        super().__init__(furniture, goal=goal, goal_azimuth=goal_azimuth, bonus=bonus)
        if goal is None or goal_azimuth is None:
            raise ConfigError("redraw2d needs the goal drawing and its azimuth")
        goal = np.asarray(goal)
        if goal.ndim != 2 or goal.shape[0] != goal.shape[1]:
            raise ConfigError(f"redraw2d: the goal must be a square (s, s) drawing, "
                              f"got shape {goal.shape}")
        try:
            w, t = float(recall_weight), float(tol)
        except (TypeError, ValueError):
            w = t = float("nan")
        if not (np.isfinite(w) and w >= 0 and np.isfinite(t) and t > 0):
            raise ConfigError(f"redraw2d: need recall_weight >= 0 and tol > 0 "
                              f"(got {recall_weight!r}, {tol!r})")
        self.recall_weight, self.tol = w, t
        self.size = int(goal.shape[0])
        self._goal = difficulty.Drawing.of(goal)

    def measures(self, state) -> dict:
        """``distance``, ``recall`` and ``phi`` of one state (uncached)."""
        lines = difficulty.line_mask(render_furniture(
            self.furniture, self.goal_azimuth, state.pose_map(), size=self.size))
        distance, recall = difficulty.distance_and_recall(lines, self._goal, self.tol)
        return {"phi": self.recall_weight * recall - distance, "distance": distance,
                "recall": float(recall), "line_pixels": int(np.count_nonzero(lines))}

    def config(self) -> dict:
        return {**super().config(), "recall_weight": self.recall_weight, "tol": self.tol,
                "privileged": True}


#: Reward name -> provider class.
REWARDS: dict[str, Callable[..., RewardProvider]] = {
    "oracle3d": Oracle3D, "learned2d": Learned2D, "redraw2d": Redraw2D}


def make_reward(name: str, furniture, *, goal=None, goal_azimuth=None,
                **kwargs) -> RewardProvider:
    """A provider by name (``oracle3d``, ``learned2d`` or ``redraw2d``) with its keyword options."""
    try:
        cls = REWARDS[name]
    except KeyError:
        raise UnknownNameError("reward", name, REWARDS) from None
    # a provider added to REWARDS before providers were told the goal's azimuth may not
    # take it: it gets it only if its constructor does
    params = inspect.signature(cls).parameters
    if "goal_azimuth" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
        kwargs["goal_azimuth"] = goal_azimuth
    try:
        return cls(furniture, goal=goal, **kwargs)
    except TypeError as exc:
        raise ConfigError(f"reward {name!r}: {exc}") from None
