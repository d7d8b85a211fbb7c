"""The assembly environment: :class:`AssembleEnv` (``assembly2d/Assemble-v1``).

Over ~600 lines because it is one class: the observation, action and reward
semantics, documented in its docstring, and the incremental action-mask bookkeeping
that keeps a step fast all belong to the environment.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from benchmark.envs.actions import ActionSpec, InvalidActionError
from benchmark.envs.goals import goal_drawing
from benchmark.rewards import make_reward
from builder import geometry
from builder.errors import ConfigError
from builder.loading import load_furniture
from builder.pointcloud import sample_state
from builder.render import render_furniture
from builder.space import MemoizedSpace
from builder.states import CORRECT, AssemblyNode, AssemblyState, Attach, EnumerationConfig

#: Node features of the graph observation (columns of ``obs["nodes"]``).
NODE_FEATURES = (
    "placed", "seed", "group", "area_share",
    "centroid_x", "centroid_y", "centroid_z",
    "rot_xx", "rot_yx", "rot_zx", "rot_xy", "rot_yy", "rot_zy",
    "size_0", "size_1", "size_2",
)
OBSERVE_ALL = ("graph", "points", "goal")
#: Bound of unit-vector components in the spaces (float32 round-off may pass 1).
_UNIT = 1.0 + 1e-4


def load(furniture, assets=None, seed: int = 0):
    """A :class:`builder.furniture.Furniture` from an id (IKEA assets, or procedural such as
    ``table_proc_0001``, which needs none) or as given.

    ``seed``: the version seed procedural furniture are generated with. A procedural id
    names different furniture in builds of different seeds (version 2's is 2), so code
    that pairs the environment's furniture with a build's must pass the build's
    (:attr:`benchmark.data.BenchmarkData.version_seed`)."""
    if isinstance(furniture, str):
        return load_furniture(furniture, assets, seed=int(seed))
    if not hasattr(furniture, "parts") or not hasattr(furniture, "groups"):
        raise ConfigError(f"furniture must be an id or a Furniture, got {furniture!r}")
    return furniture


class AssembleEnv(gym.Env):
    """Assemble one furniture by attaching parts, from its seed part to the complete state.

    The seed part starts at its target pose. Each step attaches one unplaced part to a
    placed one through a site pair at an angle (the dataset's attach options); the
    result snaps to a target slot when it lands on one.

    Action
    ------
    ``Discrete(n)`` over the furniture's fixed action list (:attr:`actions`, one
    :class:`ActionSpec` per (placed part ``to``, part ``part``, attach option), every
    ordered part pair in a deterministic order; the seed part is never a ``part``).
    An action is *valid* in a state iff ``to`` is placed, ``part`` is not, the result
    is not a placement already occupied and interpenetrates no placed part beyond the
    dataset's tolerance. :meth:`action_masks` (the sb3-contrib convention) and
    ``info["action_mask"]`` give the valid ones, ``(n,) int8`` (1 = valid), the type
    ``Discrete.sample(mask=...)`` requires.

    An invalid action (masked, or an integer out of range) leaves the state unchanged,
    returns the unchanged observation and reward ``-invalid_penalty``, counts towards
    the step limit and sets ``info["invalid_action"]``. A value that is no integer at
    all raises :class:`InvalidActionError`.

    Observation
    -----------
    A ``Dict`` (keys per ``observe``; coordinates are bounded by the furthest any
    chain of attaches can reach, :meth:`_reach`, unit-vector components by 1 + 1e-4):

    - ``nodes`` : ``(max_parts, 16) float32``, one row per part (padded with zeros):
      placed flag, seed flag, group index / (groups - 1), area share, centroid in the
      complete furniture's normalized frame (3, zero if unplaced), first two columns of
      the rotation (6, zero if unplaced), principal sizes of the part (3, normalized);
      names in :data:`NODE_FEATURES`;
    - ``adjacency`` : ``(max_parts, max_parts) float32``, 1 where a connection was
      made between two parts (symmetric);
    - ``node_mask`` : ``(max_parts,) float32``, 1 for the furniture's parts;
    - ``points`` : ``(n_points, 6) float32``, the current state's cloud (x y z, normal)
      by :func:`builder.pointcloud.sample_state`, normalized frame, drawn from the
      episode's seed (``observe`` without ``"points"`` drops it);
    - ``goal`` : ``(goal_size, goal_size, 1) uint8``, the manual view of the complete
      furniture at ``goal_azimuth`` (:func:`builder.render.render_furniture`), channel
      last as SB3's and most CNN policies' image spaces expect (``(goal_size,
      goal_size)`` in ``Assemble-v0``).

    Reward
    ------
    From the provider ``reward`` (:mod:`benchmark.rewards`, ``oracle3d`` or
    ``learned2d``, options ``reward_kwargs``): ``phi(s') - phi(s)`` for a valid step,
    plus ``bonus * phi(s')`` when every part is placed; ``-invalid_penalty`` for an
    invalid action.

    Episode end
    -----------
    Terminated when every part is placed, or when no valid action is left (a dead
    end, ``info["dead_end"]``). Truncated after ``max_steps`` steps (default
    ``2 * (parts - 1)``; invalid actions count). ``info`` always holds ``success``
    (every part placed, every one where a part of its group belongs),
    ``correct_connections`` and ``wrong_connections`` (placed non-seed parts at / off
    a target slot), ``n_placed``, ``state_id``, ``kind``, ``action_mask`` and the
    reward provider's terms (``reward_terms``); after a valid step also ``action``,
    ``family`` (``correct`` or the error family) and ``placed_part`` (the part placed:
    an interchangeable sibling of the action's part when that one lands in the
    sibling's free slot, as they are one and the same).

    Version History
    ---------------
    - v1: ``obs["goal"]`` is ``(goal_size, goal_size, 1) uint8`` (channel last, as SB3
      and CNN policies expect) and the action mask (:meth:`action_masks`,
      ``info["action_mask"]``) is ``int8``, so that
      ``env.action_space.sample(mask=env.unwrapped.action_masks())`` works. The
      observation space changed, hence the new version; dynamics, rewards and the action
      list are unchanged.
    - v0: initial release (goal ``(goal_size, goal_size)``, bool mask); still
      registered, with the v1 mask.

    Parameters
    ----------
    furniture : str or Furniture
        A furniture id (loaded from ``assets``) or a loaded furniture.
    assets : path, optional
        Folder of IKEA-env XML+STL (default: ``$ASSEMBLY2D_ASSETS``, then the cache).
    reward : str
    reward_kwargs : dict, optional
    max_steps : int, optional
    n_points : int
        Size of the observed cloud.
    max_parts : int
        Padding of the graph arrays.
    goal_azimuth : float
        Degrees; 45 is a front view (the test split's views are 0-89).
    goal_size : int
    invalid_penalty : float
    observe : tuple of str
        Subset of ``("graph", "points", "goal")``.
    max_wrong : int, optional
        At most this many misplaced parts (the dataset's enumeration caps it at 2);
        ``None`` (default): no cap, as a cap would tell the agent which attaches are
        correct.
    render_mode : ``"rgb_array"`` or None
        ``render()`` draws the current state like the goal, ``(goal_size, goal_size, 3)
        uint8`` (grey lines in all three channels).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(
        self,
        furniture,
        assets=None,
        reward: str = "oracle3d",
        reward_kwargs: dict | None = None,
        max_steps: int | None = None,
        n_points: int = 2048,
        max_parts: int = 16,
        goal_azimuth: float = 45.0,
        goal_size: int = 256,
        invalid_penalty: float = 0.1,
        observe: tuple[str, ...] = OBSERVE_ALL,
        max_wrong: int | None = None,
        goal_channel: bool = True,
        render_mode: str | None = None,
    ):

        f = load(furniture, assets)
        self.furniture = f
        if f.n_parts > max_parts:
            raise ConfigError(f"furniture {f.id!r} has {f.n_parts} parts, more than "
                              f"max_parts={max_parts}")
        bad = sorted(set(observe) - set(OBSERVE_ALL))
        if bad or not observe:
            raise ConfigError(f"observe: choose from {', '.join(OBSERVE_ALL)}, got {observe!r}")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if n_points < 1 and "points" in observe:
            raise ConfigError(f"n_points must be positive, got {n_points}")
        self.observe = tuple(k for k in OBSERVE_ALL if k in observe)
        self.render_mode = render_mode
        self.max_parts = int(max_parts)
        self.n_points = int(n_points)
        self.goal_azimuth, self.goal_size = float(goal_azimuth), int(goal_size)
        self.invalid_penalty = float(invalid_penalty)
        self.max_wrong = max_wrong
        self.max_steps = int(max_steps) if max_steps is not None else 2 * (f.n_parts - 1)
        if self.max_steps < 1:
            raise ConfigError(f"max_steps must be at least 1, got {max_steps}")
        self.space = MemoizedSpace(f, EnumerationConfig())
        self.goal = goal_drawing(f, self.goal_azimuth, self.goal_size)
        self._goal_obs = self.goal[:, :, None] if goal_channel else self.goal
        self.reward_name = reward
        self.reward_kwargs = dict(reward_kwargs or {})
        self.rewarder = make_reward(reward, f, goal=self.goal, goal_azimuth=self.goal_azimuth,
                                    **self.reward_kwargs)

        # the fixed action list: every (to, part, option), deterministic order
        specs, self._opt_of = [], []
        for a in range(f.n_parts):
            for b in range(f.n_parts):
                if a == b or b == f.seed:
                    continue
                for opt in self.space.option_list(a, b):
                    sa, sb, ang, fa, fb, fam = opt
                    specs.append(ActionSpec(len(specs), a, b, int(sa), int(sb), float(ang),
                                            bool(fa), bool(fb), fam))
                    self._opt_of.append(opt)
        if not specs:
            raise ConfigError(f"furniture {f.id!r} has no attach options")
        self.actions: tuple[ActionSpec, ...] = tuple(specs)
        self._by_to = [[s.index for s in specs if s.to == a] for a in range(f.n_parts)]
        self._by_part = [[s.index for s in specs if s.part == b] for b in range(f.n_parts)]
        self.action_space = spaces.Discrete(len(specs))

        p = self.max_parts
        reach = self._reach()
        obs_spaces: dict[str, spaces.Space] = {}
        if "graph" in self.observe:
            lo = np.zeros((p, len(NODE_FEATURES)), np.float32)
            hi = np.ones((p, len(NODE_FEATURES)), np.float32)
            lo[:, 4:7], hi[:, 4:7] = -reach, reach
            lo[:, 7:13], hi[:, 7:13] = -_UNIT, _UNIT
            hi[:, 13:16] = reach
            obs_spaces["nodes"] = spaces.Box(lo, hi, dtype=np.float32)
            obs_spaces["adjacency"] = spaces.Box(0.0, 1.0, (p, p), np.float32)
            obs_spaces["node_mask"] = spaces.Box(0.0, 1.0, (p,), np.float32)
        if "points" in self.observe:
            lo = np.full((self.n_points, 6), -_UNIT, np.float32)
            lo[:, :3] = -reach
            obs_spaces["points"] = spaces.Box(lo, -lo, dtype=np.float32)
        if "goal" in self.observe:
            obs_spaces["goal"] = spaces.Box(0, 255, self._goal_obs.shape, np.uint8)
        self.observation_space = spaces.Dict(obs_spaces)
        self._static_nodes = self._part_features()
        self._node_mask = np.zeros(p, np.float32)
        self._node_mask[: f.n_parts] = 1.0

        seed_part = f.seed
        g_seed = int(self.space.group_of[seed_part])
        start = AssemblyNode((None,) * f.n_parts, (CORRECT,) * f.n_parts, ())
        self._start = start.with_part(seed_part, g_seed, self.space.own_slot[seed_part],
                                      CORRECT, None)
        self._start_valid: dict | None = None
        self._node = None

    # ------------------------------------------------------------------ features
    def _reach(self) -> float:
        """A bound on any coordinate of any state, normalized frame.

        Each attach puts a part's frame within (site offset on the placed part + site
        offset on the new part) of the placed part's frame, or at a weld pair's
        relative pose; its points lie within its own radius of its frame. Summing the
        worst case over a chain of every part bounds all states, wrong ones included.
        """
        f, sp = self.furniture, self.space
        radius = max(float(np.linalg.norm(p.vertices, axis=1).max()) for p in f.parts)
        site = max((float(np.linalg.norm(s.frame[:3, 3])) for s in f.sites), default=0.0)
        weld = max((float(np.linalg.norm(r[:3, 3])) for r in sp.weld_only.values()),
                   default=0.0)
        seed = f.parts[f.seed]
        start = float(np.linalg.norm(geometry.transform_points(seed.target, seed.vertices),
                                     axis=1).max())
        norm = f.normalization
        far = start + (f.n_parts - 1) * (max(2.0 * site, weld) + 2.0 * radius)
        return float(norm[0, 0] * far + np.linalg.norm(norm[:3, 3]) + 1e-3)

    def _part_features(self) -> np.ndarray:
        f = self.furniture
        out = np.zeros((self.max_parts, len(NODE_FEATURES)), np.float32)
        scale = float(f.normalization[0, 0])
        total = sum(p.area for p in f.parts)
        ng = max(1, len(f.groups) - 1)
        for p in f.parts:
            i = p.index
            out[i, 1] = float(i == f.seed)
            out[i, 2] = float(f.group_of[i]) / ng
            out[i, 3] = p.area / total
            out[i, 13:16] = np.sqrt(np.maximum(p.moments[1][::-1], 0.0)) * scale
        return out

    # ------------------------------------------------------------------ validity
    def _collisions(self, parts, keys, fixed: int, fixed_at) -> np.ndarray:
        """``(k,) bool``: placements ``keys[j] = (g, pid)`` of ``parts[j]`` that
        interpenetrate placed part ``fixed`` at ``fixed_at = (g, pid)`` (the dataset's
        test; a vectorized bounding-ball pre-test skips the pairs far apart)."""
        sp = self.space
        out = np.zeros(len(parts), bool)
        if not len(parts):
            return out
        poses = np.stack([sp.pose(b, g, pid) for b, (g, pid) in zip(parts, keys, strict=True)])
        clear = sp.clear_of(parts, poses, fixed, sp.pose(fixed, *fixed_at))
        for j in np.flatnonzero(~clear).tolist():
            out[j] = sp.collides(fixed, *fixed_at, parts[j], *keys[j])
        return out

    def _candidates(self, node, to: int, valid: dict, occupied: set) -> None:
        """Add the valid actions attaching onto newly placed part ``to``."""
        sp = self.space
        ga, pa = node.assign[to]
        n_wrong = node.n_wrong(sp) if self.max_wrong is not None else 0
        rows = []  # (action, part, (group, pid), slot, family)
        for i in self._by_to[to]:
            b = self.actions[i].part
            if node.assign[b] is not None:
                continue
            # a part landing in an interchangeable sibling's slot places that sibling
            # (they are one and the same); the part itself if the sibling is placed
            who, pid, slot, fam = sp.place(to, ga, pa, b, self._opt_of[i])
            if node.assign[who] is not None:
                who = b
            gb = int(sp.group_of[b])
            if (gb, pid) in occupied:
                continue  # the same placement twice: parts inside each other
            if self.max_wrong is not None and not slot and n_wrong >= self.max_wrong:
                continue
            rows.append((i, b, who, (gb, int(pid)), bool(slot), fam))
        if not rows:
            return
        # one test per distinct (part, placement); parts of a group collide alike
        uniq = list(dict.fromkeys((b, k) for _, b, _, k, _, _ in rows))
        alive = np.ones(len(uniq), bool)
        for c in node.placed():
            idx = np.flatnonzero(alive)
            if not len(idx):
                break
            hit = self._collisions([uniq[j][0] for j in idx], [uniq[j][1] for j in idx],
                                   c, node.assign[c])
            alive[idx[hit]] = False
        ok = {u for u, a in zip(uniq, alive, strict=True) if a}
        for i, b, who, (gb, pid), slot, fam in rows:
            if (b, (gb, pid)) in ok:
                valid[i] = (who, gb, pid, slot, fam)

    def _after_place(self, node, part: int, valid: dict, occupied: set) -> None:
        """Update ``valid`` in place after ``part`` was placed (``node`` is the new state)."""
        sp = self.space
        at = node.assign[part]
        for i in self._by_part[part]:
            valid.pop(i, None)
        cap = self.max_wrong is not None and node.n_wrong(sp) >= self.max_wrong
        items = [(i, v) for i, v in valid.items() if not (cap and not v[3])]
        uniq = list(dict.fromkeys((self.actions[i].part, (v[1], v[2])) for i, v in items))
        hit = self._collisions([u[0] for u in uniq], [u[1] for u in uniq], part, at)
        bad = {u for u, h in zip(uniq, hit, strict=True) if h or u[1] == at}
        new = {}
        for i, (who, gb, pid, slot, fam) in items:
            if (self.actions[i].part, (gb, pid)) in bad:
                continue
            # it would have placed the sibling just placed: now the part itself
            new[i] = (self.actions[i].part if who == part else who, gb, pid, slot, fam)
        valid.clear()
        valid.update(new)
        self._candidates(node, part, valid, occupied)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start from the seed part alone. ``seed`` seeds :attr:`np_random`, which draws
        the episode's cloud-sampling key."""
        super().reset(seed=seed)
        if self._start_valid is None:
            valid: dict = {}
            occupied = {self._start.assign[self.furniture.seed]}
            self._candidates(self._start, self.furniture.seed, valid, occupied)
            self._start_valid = valid
        self._node = self._start
        self._occupied = {self._start.assign[self.furniture.seed]}
        self._valid = dict(self._start_valid)
        self._t = 0
        self._episode_key = int(self.np_random.integers(0, 2**63 - 1))
        self._state = self._node.to_state(self.space)
        self._phi, self._terms = self.rewarder.scores([self._state])[0]
        self._mask = None
        self._obs = self._observe()
        info = self._info(invalid=False, reward_terms=self._terms)
        return {k: v.copy() for k, v in self._obs.items()}, info

    def step(self, action):
        if self._node is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        i = self._index(action)
        self._t += 1
        if i is None or i not in self._valid:
            info = self._info(invalid=True, reward_terms=self._terms)
            done = self._done()
            truncated = self._t >= self.max_steps and not done
            obs = {k: v.copy() for k, v in self._obs.items()}  # callers keep what they get
            return obs, -self.invalid_penalty, done, truncated, info
        spec = self.actions[i]
        who, gb, pid, slot, fam = self._valid[i]
        opt = self._opt_of[i]
        step = Attach(spec.to, opt[0], who, opt[1], float(opt[2]), fam)
        node = self._node.with_part(who, gb, pid, fam, step)
        self._node = node
        self._occupied.add((gb, pid))
        self._after_place(node, who, self._valid, self._occupied)
        self._mask = None
        state = node.to_state(self.space)
        complete = len(state.placed) == self.furniture.n_parts
        phi, terms = self.rewarder.scores([state])[0]
        reward = self.rewarder.reward(self._phi, phi, complete)
        self._state, self._phi, self._terms = state, phi, terms
        self._obs = self._observe()
        info = self._info(invalid=False, reward_terms=terms, action=spec.index, family=fam)
        info["placed_part"] = who
        done = self._done()
        obs = {k: v.copy() for k, v in self._obs.items()}
        return obs, reward, done, self._t >= self.max_steps and not done, info

    def render(self):
        """The current state drawn like the goal, ``(goal_size, goal_size, 3) uint8``."""
        if self.render_mode != "rgb_array" or self._node is None:
            return None

        img = render_furniture(self.furniture, self.goal_azimuth, self._state.pose_map(),
                               size=self.goal_size)
        return np.repeat(img[:, :, None], 3, axis=2)

    # --------------------------------------------------------------- inspection
    def action_masks(self) -> np.ndarray:
        """``(n_actions,) int8``, 1 where an action is valid now (sb3-contrib's MaskablePPO
        hook; int8 is what ``Discrete.sample(mask=...)`` takes)."""
        if self._mask is None:
            m = np.zeros(self.action_space.n, np.int8)
            if self._node is not None and self._valid:
                m[np.fromiter(self._valid, np.int64)] = 1
            m.setflags(write=False)
            self._mask = m
        return self._mask.copy()

    def valid_actions(self) -> np.ndarray:
        """``(k,) int64`` valid action indices, ascending."""
        return np.array(sorted(self._valid), np.int64)

    def correct_actions(self) -> np.ndarray:
        """``(k,) int64`` the valid actions that place a part at one of its slots in the
        goal, ascending: from a correct state, the attaches that keep it correct (what
        ``info["wrong_connections"]`` counts the others of)."""
        return np.array(sorted(i for i, v in self._valid.items() if v[3]), np.int64)

    @property
    def state(self) -> AssemblyState:
        """The current state, as the dataset represents it."""
        return self._state

    @property
    def potential(self) -> float:
        """The reward provider's ``phi`` of the current state."""
        return self._phi

    def peek(self, actions) -> np.ndarray:
        """Rewards the valid ``actions`` would get now, without taking them.

        Side-effect free for the episode (state, RNG, step count); only caches grow.

        Returns
        -------
        rewards : (len(actions),) float64
            ``nan`` for an action that is not valid now.
        """
        acts = np.atleast_1d(np.asarray(actions, dtype=np.int64))
        out = np.full(len(acts), np.nan)
        got = self.successors(acts)
        rows = [k for k, s in enumerate(got) if s is not None]
        states = [got[k] for k in rows]
        for k, s, (phi, _) in zip(rows, states, self.rewarder.scores(states), strict=True):
            out[k] = self.rewarder.reward(self._phi, phi,
                                          len(s.placed) == self.furniture.n_parts)
        return out

    def successors(self, actions) -> list:
        """The states the ``actions`` would lead to now (``None`` for an invalid one),
        as the dataset represents them; side-effect free, no reward computed."""
        acts = np.atleast_1d(np.asarray(actions, dtype=np.int64))
        out = []
        for i in acts.tolist():
            hit = self._valid.get(i)
            if hit is None:
                out.append(None)
                continue
            who, gb, pid, _, fam = hit
            out.append(self._node.with_part(who, gb, pid, fam, None).to_state(self.space))
        return out

    def describe_action(self, action: int) -> dict:
        return self.actions[int(action)].describe(self.furniture)

    # ------------------------------------------------------------------ helpers
    def _index(self, action) -> int | None:
        """The action as an index, ``None`` when out of range."""
        a = action
        if isinstance(a, np.ndarray):
            if a.size != 1:
                raise InvalidActionError(f"action must be one integer, got an array {a.shape}")
            a = a.reshape(()).item()
        if isinstance(a, np.generic):
            a = a.item()
        if isinstance(a, bool) or not isinstance(a, int):
            raise InvalidActionError(f"action must be an integer, got {action!r}")
        return a if 0 <= a < self.action_space.n else None

    def _done(self) -> bool:
        return len(self._state.placed) == self.furniture.n_parts or not self._valid

    def _counts(self) -> tuple[int, int]:
        sp = self.space
        wrong = sum(1 for a in self._node.assign if a is not None and not sp.is_slot(*a))
        return len(self._state.placed) - 1 - wrong, wrong

    def _info(self, *, invalid: bool, reward_terms: dict, action: int | None = None,
              family: str | None = None) -> dict:
        correct, wrong = self._counts()
        n = self.furniture.n_parts
        complete = len(self._state.placed) == n
        info = {
            "success": bool(complete and wrong == 0),
            "correct_connections": int(correct),
            "wrong_connections": int(wrong),
            "n_connections": n - 1,
            "n_placed": len(self._state.placed),
            "state_id": self._state.id,
            "kind": self._state.kind,
            "invalid_action": bool(invalid),
            "dead_end": bool(not complete and not self._valid),
            "action_mask": self.action_masks(),
            "potential": float(self._phi),
            "reward_terms": dict(reward_terms),
            "step": self._t,
        }
        if action is not None:
            info["action"] = int(action)
            info["family"] = family
        return info

    def _observe(self) -> dict:
        f = self.furniture
        obs: dict = {}
        if "graph" in self.observe:
            nodes = self._static_nodes.copy()
            adj = np.zeros((self.max_parts, self.max_parts), np.float32)
            norm = f.normalization
            for part, pose in zip(self._state.placed, self._state.poses, strict=True):
                full = norm @ pose
                c = f.parts[part].moments[0]
                nodes[part, 0] = 1.0
                nodes[part, 4:7] = full[:3, :3] @ c + full[:3, 3]
                rot = full[:3, :3] / norm[0, 0]
                nodes[part, 7:13] = rot[:, :2].T.ravel()
            for s in self._node.steps:
                adj[s.to, s.part] = adj[s.part, s.to] = 1.0
            obs["nodes"] = nodes
            obs["adjacency"] = adj
            obs["node_mask"] = self._node_mask.copy()
        if "points" in self.observe:

            # keyed by the number of parts placed: an invalid action resamples nothing
            rng = geometry.rng_for("assemble-points", f.id, self._episode_key,
                                   len(self._state.placed))
            pts, nrm = sample_state(f, self._state, self.n_points, rng)
            obs["points"] = np.concatenate([pts, nrm], axis=1).astype(np.float32)
        if "goal" in self.observe:
            obs["goal"] = np.array(self._goal_obs)
        return obs


def make_env(furniture, **kwargs) -> AssembleEnv:
    """``AssembleEnv(furniture, **kwargs)`` without Gymnasium's wrappers."""
    return AssembleEnv(furniture, **kwargs)
