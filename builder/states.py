"""Assembly states and their enumeration.

An assembly grows from the seed part, which stays at its target pose; each attach
places one more part through :class:`builder.space.AssemblySpace` (the physics: where a
part goes, whether it snaps to a slot, whether it interpenetrates). This module holds
what a state *is* (:class:`AssemblyState`, its kind and error families) and the
breadth-first enumeration of the states reachable from the seed, capped and stratified.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import time
from dataclasses import dataclass, field

import numpy as np

from builder import geometry
from builder.errors import FurnitureError
from builder.space import (  # noqa: F401 - the families are part of this module's API
    ANGLES_90,
    CORRECT,
    ERROR_FAMILIES,
    WELD,
    WRONG_ANGLE,
    WRONG_END,
    WRONG_FACE,
    WRONG_SITE,
    AssemblySpace,
)

COMPLETE, INCOMPLETE, MISASSEMBLED = "complete", "incomplete", "misassembled"


@dataclass(frozen=True)
class Attach:
    """One attach action: part ``part`` joined to placed part ``to``.

    ``site_to`` and ``site_part`` index ``Furniture.sites``; ``angle`` is in degrees.
    ``family`` is ``"correct"`` or the error family this attach commits.
    """

    to: int
    site_to: int
    part: int
    site_part: int
    angle: float
    family: str = CORRECT


@dataclass(frozen=True, eq=False)
class AssemblyState:
    """A set of placed parts with their poses.

    Attributes
    ----------
    furniture : str
        Furniture id.
    placed : tuple of int
        Placed part indices, ascending.
    poses : (len(placed), 4, 4) float64
        Pose of each placed part (same order) in the assembled frame.
    kind : str
        ``complete``, ``incomplete`` or ``misassembled``.
    wrong : tuple of int
        Placed parts that are not where any part of their group belongs.
    errors : tuple of str
        Error families committed (sorted, unique).
    steps : tuple of Attach
        The attach sequence from the seed that produced the state.
    key : str
        Canonical geometric key (equal geometry, equal key).
    """

    furniture: str
    placed: tuple[int, ...]
    poses: np.ndarray
    kind: str
    wrong: tuple[int, ...] = ()
    errors: tuple[str, ...] = ()
    steps: tuple[Attach, ...] = field(default=())
    key: str = ""

    @property
    def label(self) -> int:
        return int(self.kind == COMPLETE)

    @property
    def n_placed(self) -> int:
        return len(self.placed)

    @property
    def id(self) -> str:
        """Unique, deterministic id: ``<furniture>-<kind initial><n placed>-<digest>``."""
        digest = hashlib.sha256(self.key.encode()).hexdigest()[:10]
        return f"{self.furniture}-{self.kind[0]}{self.n_placed:02d}-{digest}"

    def pose_of(self, part: int) -> np.ndarray:
        return self.poses[self.placed.index(part)]

    def pose_map(self) -> dict[int, np.ndarray]:
        return dict(zip(self.placed, self.poses, strict=True))


# ====================================================================== enumeration
@dataclass
class EnumerationConfig:
    """Knobs of the enumeration; a dataset version freezes one of these.

    Tolerances are fractions of the furniture's assembled bounding-box diagonal.

    Bounds. Time and memory per furniture are bounded by counts of attach options
    tried, which are deterministic (the same furniture and config give the same
    states on any machine, loaded or not), and only as a safety net by seconds:

    - ``option_budget``, per layer (states with the same number of parts placed):
      checked before each state is expanded, so a layer may overrun it by one
      state's options (kept so for version 1.0.0's bytes);
    - ``option_budget_total``, over all layers: checked at every attach option, each
      layer getting at most its fair share of what is left (``left // layers to
      go``), so a furniture of hundreds of parts still reaches its deep layers.
      Memory follows (one option makes at most one state);
    - ``seconds_budget_layer`` and ``seconds_budget``: wall-clock limits per layer
      and in total, far above what any furniture of versions 1 and 2 needs. A
      wall-clock bound makes the result depend on the machine's speed, so it is
      never the primary bound; tripping one is recorded in the counts
      (``bounded_by``) so that a build can be seen to be machine-dependent.

    A search that a budget stopped records ``exhaustive: false`` (as expand caps
    do) and ``bounded_by`` naming the budgets; if it stopped short of the complete
    assembly, the correct assembly is finished one correct attach at a time, so the
    furniture keeps its positive.

    The budgets other than ``option_budget`` came after version 1.0.0: at their
    defaults they stop no furniture of versions 1 and 2 (same MANIFEST), and
    :meth:`to_dict` leaves them out while at their defaults, so those versions'
    recorded configs and fingerprints keep their bytes.
    """

    cap: int = 1000  # negatives kept per furniture
    seed: int = 0  # version seed for the stratified cap
    max_wrong: int = 2  # misplaced parts a state may hold
    expand_cap: int = 60  # misassembled states per layer (parts placed) expanded further
    expand_cap_correct: int = 20  # correct states per layer expanded further
    option_budget: int = 20000  # attach options tried per layer, bounding the time per furniture
    same_tol: float = 0.01  # max surface deviation for two placements to be one
    penetration_tol: float = 0.01  # depth beyond which a point is inside another part
    penetration_frac: float = 0.02  # share of a part's samples allowed that deep
    option_budget_total: int = 500_000  # attach options in all layers (fair share per layer)
    seconds_budget_layer: float = 300.0  # safety net per layer, recorded when it trips
    seconds_budget: float = 900.0  # safety net per furniture, recorded when it trips

    def to_dict(self) -> dict:
        """The fields, leaving out :data:`LATE_FIELDS` that are at their defaults."""
        d = dataclasses.asdict(self)
        for name in LATE_FIELDS:
            if d[name] == EnumerationConfig.__dataclass_fields__[name].default:
                del d[name]
        return d


#: Fields added after version 1.0.0, recorded only when changed from their defaults.
LATE_FIELDS = ("option_budget_total", "seconds_budget_layer", "seconds_budget")


@dataclass
class Enumeration:
    """The enumerated states of one furniture.

    ``states`` holds the complete state first, then the kept negatives in a
    deterministic order; ``counts`` the numbers by kind and error family, before
    and after capping.
    """

    furniture: str
    states: list[AssemblyState]
    counts: dict
    exhaustive: bool
    residuals: list[dict]
    #: every enumerated negative before the cap (summaries: ``kind``, ``errors``,
    #: ``node``) and the space that turns one into a state (``node.to_state(space)``)
    pool: list = field(default_factory=list, repr=False)
    space: object = field(default=None, repr=False)
    #: options tried (in all, per layer), seconds, budgets that stopped the search
    effort: dict = field(default_factory=dict)

    @property
    def complete(self) -> AssemblyState:
        for s in self.states:
            if s.kind == COMPLETE:
                return s
        raise FurnitureError(self.furniture, None, "enumeration found no complete assembly")


def enumerate_states(
    f, config: EnumerationConfig | None = None, progress: bool = False
) -> Enumeration:
    """All assembly states of a furniture reachable from its seed part, capped.

    Layer by layer (number of parts placed), every attach option of every state
    is tried: correct site pairs at every angle (wrong angle where the geometry
    differs), connectors meant for other parts (wrong site), connectors on face
    landmarks (wrong face) and parts mounted by their own face landmark (wrong
    end). Results that interpenetrate are rejected; equal geometry is one state
    (interchangeable parts and part self-symmetry included). Layers beyond
    ``expand_cap`` states are expanded from a deterministic stratified sample,
    which makes ``exhaustive`` false; so does any budget of
    :class:`EnumerationConfig` that stops a layer early (see there for the bounds).
    """
    cfg = config or EnumerationConfig()
    sp = AssemblySpace(f, cfg)
    n = f.n_parts
    seed = f.seed
    g_seed = int(sp.group_of[seed])
    # a state during enumeration: assignment part -> (group, pid) or None, families per part
    start = _Node((None,) * n, (CORRECT,) * n, ())
    start = start.with_part(seed, g_seed, sp.own_slot[seed], CORRECT, None)
    found: dict[tuple, _Node] = {start.key(): start}
    layer = [start]
    exhaustive = True
    rejected: set[tuple] = set()
    t_start = time.monotonic()
    used = 0  # attach options tried in all layers
    per_layer: list[int] = []
    bounded_by: set[str] = set()
    frontier = start  # a correct state of the deepest layer reached
    for depth in range(1, n):
        nxt: dict[tuple, _Node] = {}
        tried = 0
        # this layer's fair share of what is left of the total budget
        share = (cfg.option_budget_total - used) // (n - depth)
        t_layer = time.monotonic()
        stop = ""
        for node in layer:
            if tried >= cfg.option_budget:
                exhaustive = False
                break
            placed = node.placed()
            n_wrong = node.n_wrong(sp)
            occupied = {node.assign[c] for c in placed}
            node_key = node.key()
            balls = np.stack([sp.sphere(c, *node.assign[c]) for c in placed])
            for a in placed:
                ga, pa = node.assign[a]
                for b in sp.partners(a):
                    if node.assign[b] is not None:
                        continue
                    opts = sp.option_list(a, b)
                    now = time.monotonic()
                    if now - t_start > cfg.seconds_budget:
                        stop = "seconds_total"
                    elif now - t_layer > cfg.seconds_budget_layer:
                        stop = "seconds_layer"
                    elif tried + len(opts) > share:
                        stop = "options_total"
                        opts = opts[: max(0, share - tried)]
                    if stop.startswith("seconds"):
                        break
                    tried += len(opts)
                    for opt in opts:
                        part, pid, slot, family = sp.place(a, ga, pa, b, opt)
                        if node.assign[part] is not None:
                            part = b  # the slot's own part is placed already: keep b
                        gb = int(sp.group_of[part])
                        if (gb, pid) in occupied:
                            continue  # the same placement twice: parts inside each other
                        if not slot and n_wrong >= cfg.max_wrong:
                            continue
                        k = tuple(sorted((*node_key, (gb, pid))))
                        if k in found or k in nxt or k in rejected:
                            continue  # geometry alone decides both, so one look is enough
                        # only parts whose balls touch can collide (the same answer, faster)
                        near = sp.near(balls, part, gb, pid)
                        if any(
                            sp.collides(c, *node.assign[c], part, gb, pid)
                            for c, m in zip(placed, near, strict=True)
                            if m
                        ):
                            rejected.add(k)
                            continue
                        step = Attach(a, opt[0], part, opt[1], float(opt[2]), family)
                        nxt[k] = node.with_part(part, gb, pid, family, step, slot)
                    if stop:
                        break
                if stop:
                    break
            if stop:
                break
        used += tried
        per_layer.append(tried)
        if stop:
            exhaustive = False
            bounded_by.add(stop)
        found.update(nxt)
        # correct states first, so the option budget never starves the way to completion
        layer = [v for v in nxt.values() if not v.n_wrong(sp)]
        n_correct = len(layer)
        if layer:
            frontier = layer[0]
        layer += [v for v in nxt.values() if v.n_wrong(sp)]
        if n_correct > cfg.expand_cap_correct or len(layer) - n_correct > cfg.expand_cap:
            exhaustive = False
            layer = _stratified(
                layer, cfg.expand_cap, sp, geometry.rng_for(cfg.seed, f.id, "expand", depth)
            )
        if stop == "seconds_total" or not layer:
            break
    if bounded_by and not any(len(k) == n for k in found):
        # a budget stopped the search short of the complete assembly: finish it
        for node in _finish(sp, frontier):
            found.setdefault(node.key(), node)
    # summaries first; full states (poses, keys) only for what is kept
    summaries = [node.summary(sp) for node in found.values()]
    complete = [s for s in summaries if s.kind == COMPLETE]
    negatives = [s for s in summaries if s.kind != COMPLETE]
    counts = {
        "complete": len(complete),
        "total_before_cap": len(summaries),
        "before_cap": _count(summaries),
    }
    kept = _cap(negatives, cfg.cap, geometry.rng_for(cfg.seed, f.id, "cap"))
    if not complete:
        raise FurnitureError(
            f.id, f.source, "the complete assembly is not reachable from the seed part via sites"
        )
    final = [s.node.to_state(sp) for s in complete + kept]
    counts.update(_count(final))
    counts["total_after_cap"] = len(final)
    counts["exhaustive"] = exhaustive
    if bounded_by:  # only then: records of searches no new budget stopped keep their bytes
        counts["bounded_by"] = sorted(bounded_by)
    effort = {
        "options": used,
        "options_per_layer": per_layer,
        "seconds": round(time.monotonic() - t_start, 3),
        "bounded_by": sorted(bounded_by),
    }
    return Enumeration(f.id, final, counts, exhaustive, sp.residuals, pool=negatives, space=sp,
                       effort=effort)


def _finish(sp: AssemblySpace, node: _Node) -> list[_Node]:
    """Correct states from ``node`` to the complete assembly, one correct attach each.

    The first attach (in the enumeration's own order) that puts a part at a free slot
    of its group without collision is taken; ``[]`` if none leads on.
    """
    out = []
    n = len(node.assign)
    while len(node.placed()) < n:
        placed = node.placed()
        occupied = {node.assign[c] for c in placed}
        step = None
        for a in placed:
            ga, pa = node.assign[a]
            for b in sp.partners(a):
                if node.assign[b] is not None:
                    continue
                for opt in sp.option_list(a, b):
                    part, pid, slot, family = sp.place(a, ga, pa, b, opt)
                    if not slot:
                        continue
                    if node.assign[part] is not None:
                        part = b
                    gb = int(sp.group_of[part])
                    if (gb, pid) in occupied or any(
                        sp.collides(c, *node.assign[c], part, gb, pid) for c in placed
                    ):
                        continue
                    attach = Attach(a, opt[0], part, opt[1], float(opt[2]), family)
                    step = (part, gb, pid, family, attach)
                    break
                if step:
                    break
            if step:
                break
        if step is None:
            return []
        node = node.with_part(*step)
        out.append(node)
    return out


def _key(furniture_id: str, entries) -> str:
    """Canonical key from (group, representative pose) pairs: equal geometry, equal key."""
    parts = sorted(_key_entry(g, q.dtype.str, q.shape, q.tobytes()) for g, q in entries)
    return furniture_id + "|" + ";".join(text for _, text in parts)


@functools.lru_cache(maxsize=1 << 16)
def _key_entry(g, dtype: str, shape: tuple, pose: bytes) -> tuple[tuple, str]:
    """One entry of :func:`_key`: its sort key (group, rounded rows) and its text.

    Memoized by the pose's bytes: the successors of a state share all its parts' entries
    (an environment's successors and the miner build thousands of keys from few poses).
    """
    r = (np.round(np.frombuffer(pose, dtype=dtype).reshape(shape)[:3], 5) + 0.0).ravel()
    return (g, tuple(r)), f"{g}:" + ",".join(f"{v:.5f}" for v in r)


def correct_state(f, placed) -> AssemblyState:
    """The correct (incomplete or complete) state with ``placed`` parts at their targets.

    Same id as the enumeration gives the same geometry.
    """
    placed = tuple(sorted(int(p) for p in placed))
    entries = [
        (int(f.group_of[p]), f.parts[p].target @ geometry.invert(f.to_rep[p])) for p in placed
    ]
    kind = COMPLETE if len(placed) == f.n_parts else INCOMPLETE
    poses = np.stack([f.parts[p].target for p in placed])
    return AssemblyState(f.id, placed, poses, kind, key=_key(f.id, entries))


def assembly_order(f, state: AssemblyState) -> list[AssemblyState]:
    """The correct states along a complete state's attach sequence, seed first."""
    order = [f.seed] + [s.part for s in state.steps]
    return [correct_state(f, order[: k + 1]) for k in range(len(order))]


@dataclass(frozen=True)
class _Node:
    assign: tuple  # per part: (group, pid) or None
    family: tuple  # per part: family of the attach that placed it
    steps: tuple

    def with_part(self, part, g, pid, family, step, slot: bool | None = None):
        assign = list(self.assign)
        assign[part] = (int(g), int(pid))
        fam = list(self.family)
        fam[part] = family
        node = _Node(tuple(assign), tuple(fam), self.steps + ((step,) if step else ()))
        parent = self.__dict__.get("_wrong")
        if slot is not None and parent is not None:  # carry wrong() along: no O(n) rescan
            object.__setattr__(node, "_wrong", parent if slot else tuple(sorted((*parent, part))))
        return node

    def placed(self) -> list[int]:
        return [i for i, a in enumerate(self.assign) if a is not None]

    def wrong(self, sp: AssemblySpace) -> list[int]:
        # computed once per node (slots never change): layers ask many times
        hit = self.__dict__.get("_wrong")
        if hit is None:
            hit = tuple(
                i for i, a in enumerate(self.assign) if a is not None and not sp.is_slot(*a)
            )
            object.__setattr__(self, "_wrong", hit)
        return list(hit)

    def n_wrong(self, sp: AssemblySpace) -> int:
        return len(self.wrong(sp))

    def key(self) -> tuple:
        return tuple(sorted(a for a in self.assign if a is not None))

    def summary(self, sp: AssemblySpace) -> _Summary:
        wrong = self.wrong(sp)
        n_placed = len(self.assign) - self.assign.count(None)
        if wrong:
            kind = MISASSEMBLED
        elif n_placed == len(self.assign):
            kind = COMPLETE
        else:
            kind = INCOMPLETE
        return _Summary(kind, n_placed, self._errors(wrong), len(wrong), self)

    def _errors(self, wrong) -> tuple[str, ...]:
        errors = tuple(sorted({self.family[i] for i in wrong} - {CORRECT}))
        if wrong and not errors:  # a part attached correctly onto a misplaced one
            errors = tuple(sorted({s.family for s in self.steps} - {CORRECT}))
        return errors

    def pose_map(self, sp: AssemblySpace) -> dict[int, np.ndarray]:
        """Placed part -> its pose: :meth:`AssemblyState.pose_map` of :meth:`to_state`,
        without building the rest of the state (the miner tries thousands of them)."""
        return {i: sp.part_pose(i, *self.assign[i]) for i in self.placed()}

    def to_state(self, sp: AssemblySpace) -> AssemblyState:
        placed = tuple(self.placed())
        wrong = tuple(self.wrong(sp))
        if wrong:
            kind = MISASSEMBLED
        elif len(placed) == len(self.assign):
            kind = COMPLETE
        else:
            kind = INCOMPLETE
        errors = self._errors(wrong)
        poses = np.stack(list(self.pose_map(sp).values()))
        entries = [
            (g, sp.placements[g][pid]) for g, pid in (a for a in self.assign if a is not None)
        ]
        return AssemblyState(
            furniture=sp.f.id,
            placed=placed,
            poses=poses,
            kind=kind,
            wrong=wrong,
            errors=errors,
            steps=self.steps,
            key=_key(sp.f.id, entries),
        )


@dataclass(frozen=True)
class _Summary:
    kind: str
    n_placed: int
    errors: tuple
    n_wrong: int
    node: _Node


def _stratum(s) -> tuple:
    return (s.kind, s.n_placed, s.errors[0] if s.errors else "")


def _node_stratum(node: _Node, sp: AssemblySpace) -> tuple:
    wrong = node.wrong(sp)
    fam = sorted({node.family[i] for i in wrong} - {CORRECT})
    return (bool(wrong), fam[0] if fam else "")


def _stratified(
    layer: list[_Node], cap: int, sp: AssemblySpace, rng: np.random.Generator
) -> list[_Node]:
    """Every correct node (the backbone to the complete state) plus a deterministic,
    evenly stratified sample of ``cap`` misassembled ones."""
    strata: dict[tuple, list[_Node]] = {}
    correct = []
    for node in layer:
        if node.n_wrong(sp):
            strata.setdefault(_node_stratum(node, sp), []).append(node)
        else:
            correct.append(node)
    if len(correct) > sp.cfg.expand_cap_correct:
        pick = np.sort(rng.choice(len(correct), size=sp.cfg.expand_cap_correct, replace=False))
        correct = [correct[i] for i in pick]
    return correct + _even_sample(strata, cap, rng)


def _cap(states: list[_Summary], cap: int, rng: np.random.Generator) -> list[_Summary]:
    strata: dict[tuple, list[AssemblyState]] = {}
    for s in states:
        strata.setdefault(_stratum(s), []).append(s)
    kept = _even_sample(strata, cap, rng)
    return sorted(kept, key=lambda s: (s.kind, s.n_placed, s.errors, s.node.key()))


def _even_sample(strata: dict, cap: int, rng: np.random.Generator) -> list:
    """Up to ``cap`` items: each stratum gets an equal share, leftovers go to the larger ones."""
    keys = sorted(strata)
    total = sum(len(v) for v in strata.values())
    if total <= cap:
        return [x for k in keys for x in strata[k]]
    quota = dict.fromkeys(keys, 0)
    left = cap
    open_keys = list(keys)
    while left > 0 and open_keys:
        share = max(1, left // len(open_keys))
        for k in list(open_keys):
            take = min(share, len(strata[k]) - quota[k], left)
            quota[k] += take
            left -= take
            if quota[k] == len(strata[k]):
                open_keys.remove(k)
            if left == 0:
                break
    out = []
    for k in keys:
        items = strata[k]
        idx = np.sort(rng.choice(len(items), size=quota[k], replace=False))
        out.extend(items[i] for i in idx)
    return out


def _count(states: list) -> dict:
    by_kind = {k: 0 for k in (COMPLETE, INCOMPLETE, MISASSEMBLED)}
    by_family = {k: 0 for k in (WRONG_ANGLE, WRONG_SITE, WRONG_FACE, WRONG_END)}
    by_wrong: dict[str, int] = {}
    for s in states:
        by_kind[s.kind] += 1
        for e in s.errors:
            by_family[e] += 1
        if s.kind == MISASSEMBLED:
            n = str(s.n_wrong if isinstance(s, _Summary) else len(s.wrong))
            by_wrong[n] = by_wrong.get(n, 0) + 1
    return {**by_kind, "misassembled_by_family": by_family, "misassembled_by_n_wrong": by_wrong}


#: Public name of an enumeration node (per part: (group, placement id) or None, the
#: family of the attach that placed it, the attach steps); ``to_state`` gives the
#: dataset's :class:`AssemblyState` (same id for the same geometry).
AssemblyNode = _Node
