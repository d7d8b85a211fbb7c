"""Assembly states and their enumeration.

An assembly grows from the seed part, which stays at its target pose. Attaching
part B to a placed part A through sites ``s_a`` (on A) and ``s_b`` (on B) at angle
``theta`` about the site's up axis puts B at ``pose_A @ S_a @ Rz(theta) @ inv(S_b)``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from builder import geometry
from builder.errors import FurnitureError

COMPLETE, INCOMPLETE, MISASSEMBLED = "complete", "incomplete", "misassembled"
WRONG_ANGLE, WRONG_SITE, WRONG_FACE, WRONG_END = (
    "wrong_angle",
    "wrong_site",
    "wrong_face",
    "wrong_end",
)
CORRECT = "correct"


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
ANGLES_90 = (0.0, 90.0, 180.0, 270.0)
#: Site index of an attach along a weld pair that has no mating connectors.
WELD = -1
_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])  # Rx(180): a frame whose up axis points the other way


@dataclass
class EnumerationConfig:
    """Knobs of the enumeration; a dataset version freezes one of these.

    Tolerances are fractions of the furniture's assembled bounding-box diagonal.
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

    @property
    def complete(self) -> AssemblyState:
        for s in self.states:
            if s.kind == COMPLETE:
                return s
        raise FurnitureError(self.furniture, None, "enumeration found no complete assembly")


class _Space:
    """Placements, attach options and physical checks for one furniture (cached)."""

    def __init__(self, f, cfg: EnumerationConfig):
        from builder.proximity import SurfaceQuery

        self.f, self.cfg = f, cfg
        self.size = f.extent
        self.same_tol = cfg.same_tol * self.size
        self.pen_tol = cfg.penetration_tol * self.size
        self.group_of = f.group_of
        self.to_rep = f.to_rep
        self.rep_of = [g[0] for g in f.groups]
        self.queries = [SurfaceQuery(p.vertices, p.faces) for p in f.parts]
        self.samples = [p.samples for p in f.parts]
        # surface samples alone miss a part sitting inside an equal one; add interior points
        self.probe = [
            np.concatenate(
                [p.samples, _interior(p, q, geometry.rng_for("interior", f.id, p.index))]
            )
            for p, q in zip(f.parts, self.queries, strict=True)
        ]
        self.centroids = [p.moments[0] for p in f.parts]
        # placements per group, as poses of the representative's frame; slots first
        self.placements: list[list[np.ndarray]] = [[] for _ in f.groups]
        self.slot_owner: list[list[int]] = [[] for _ in f.groups]
        for p in f.parts:
            g = self.group_of[p.index]
            self.placements[g].append(p.target @ geometry.invert(self.to_rep[p.index]))
            self.slot_owner[g].append(p.index)
        self.sigs: list[np.ndarray | None] = [None for _ in f.groups]
        self.own_slot = {}
        for owners in self.slot_owner:
            for k, owner in enumerate(owners):
                self.own_slot[owner] = k
        self._collide: dict = {}
        self._pose_ids: dict = {}
        self._options: dict = {}
        self._attach: dict = {}
        self.conn = {p.index: [] for p in f.parts}
        self.faces = {p.index: [] for p in f.parts}
        for si, s in enumerate(f.sites):
            if s.kind == "connector":
                self.conn[s.part].append(si)
            elif s.landmark in ("top", "bottom"):
                self.faces[s.part].append(si)
        self.roles = [f.role_of(p.index) for p in f.parts]
        self.residuals = []
        self.site_targets = self._site_targets()
        # weld pairs without a mating connector pair still connect, at the XML's relative pose
        self.weld_only: dict[tuple[int, int], np.ndarray] = {}
        for i, j in f.welds:
            for a, b in ((i, j), (j, i)):
                if not any(
                    f.sites[sa].mates(f.sites[sb]) for sa in self.conn[a] for sb in self.conn[b]
                ):
                    self.weld_only[(a, b)] = geometry.invert(f.parts[a].target) @ f.parts[b].target
        # overlap the complete assembly itself has (dowels, grooves, loose meshes) is allowed
        ng = len(f.groups)
        self.allow = np.zeros((ng, ng))
        for a in f.parts:
            for b in f.parts:
                if a.index != b.index:
                    frac = self._deep_fraction(a.index, a.target, b.index, b.target)
                    ga, gb = self.group_of[a.index], self.group_of[b.index]
                    self.allow[ga, gb] = max(self.allow[ga, gb], frac)

    # ------------------------------------------------------------ placements
    def part_pose(self, part: int, g: int, pid: int) -> np.ndarray:
        if pid < len(self.slot_owner[g]) and self.slot_owner[g][pid] == part:
            return self.f.parts[part].target  # bit-exact assembled pose
        return self.placements[g][pid] @ self.to_rep[part]

    def deviation(self, g: int, rep_pose_a: np.ndarray, rep_pose_b: np.ndarray) -> float:
        """Max distance of the rep's samples at pose a to its surface at pose b."""
        rep = self.rep_of[g]
        rel = geometry.invert(rep_pose_b) @ rep_pose_a
        return float(
            self.queries[rep].distance(geometry.transform_points(rel, self.samples[rep])).max()
        )

    def _signature(self, g: int, rep_pose: np.ndarray) -> np.ndarray:
        """``(12,)``: world centroid and second-moment matrix of the rep at a pose.

        Equal geometry gives equal signatures (self-symmetry included), so it is a
        cheap necessary test before the surface-distance one.
        """
        rep = self.f.parts[self.rep_of[g]]
        c, values, axes = rep.moments
        r = rep_pose[:3, :3] @ axes
        m = (r * values) @ r.T
        return np.concatenate([rep_pose[:3, :3] @ c + rep_pose[:3, 3], m.ravel()])

    def placement_id(self, g: int, rep_pose: np.ndarray) -> int:
        """Id of an equal existing placement of group ``g``, registering a new one if none."""
        # the same pose reached along another path: no geometry needed
        qkey = (g, np.round(rep_pose[:3] / (1e-6 * self.size)).astype(np.int64).tobytes())
        hit = self._pose_ids.get(qkey)
        if hit is not None:
            return hit
        pid = self._placement_id(g, rep_pose)
        self._pose_ids[qkey] = pid
        return pid

    def _placement_id(self, g: int, rep_pose: np.ndarray) -> int:
        sig = self._signature(g, rep_pose)
        sigs = self._sigs(g)
        sigma = float(np.sqrt(self.f.parts[self.rep_of[g]].moments[1].max()))
        d_c = np.linalg.norm(sigs[:, :3] - sig[:3], axis=1)
        d_m = np.linalg.norm(sigs[:, 3:] - sig[3:], axis=1)
        near = np.flatnonzero((d_c <= self.same_tol) & (d_m <= 3.0 * self.same_tol * sigma))
        for k in near:
            if self.deviation(g, rep_pose, self.placements[g][k]) <= self.same_tol:
                return int(k)
        self.placements[g].append(rep_pose)
        self.sigs[g] = np.vstack([sigs, sig])
        return len(self.placements[g]) - 1

    def _sigs(self, g: int) -> np.ndarray:
        if self.sigs[g] is None:  # slots, on first use
            self.sigs[g] = np.stack([self._signature(g, q) for q in self.placements[g]])
        return self.sigs[g]

    def is_slot(self, g: int, pid: int) -> bool:
        return pid < len(self.slot_owner[g])

    # --------------------------------------------------------------- physics
    def collides(self, a: int, ga: int, pa: int, b: int, gb: int, pb: int) -> bool:
        key = (ga, pa, gb, pb) if (ga, pa) <= (gb, pb) else (gb, pb, ga, pa)
        hit = self._collide.get(key)
        if hit is None:
            hit = self._penetrates(b, self.part_pose(b, gb, pb), a, self.part_pose(a, ga, pa)) or (
                self._penetrates(a, self.part_pose(a, ga, pa), b, self.part_pose(b, gb, pb))
            )
            self._collide[key] = hit
        return hit

    def _deep_fraction(
        self, moving: int, pose_m: np.ndarray, fixed: int, pose_f: np.ndarray
    ) -> float:
        """Share of ``moving``'s probe points deeper than the tolerance inside ``fixed``."""
        pts = geometry.transform_points(geometry.invert(pose_f) @ pose_m, self.probe[moving])
        fp = self.f.parts[fixed]
        lo, hi = fp.vertices.min(axis=0) + self.pen_tol, fp.vertices.max(axis=0) - self.pen_tol
        near = np.all((pts > lo) & (pts < hi), axis=1)
        if not near.any():
            return 0.0
        depth = self.queries[fixed].penetration(pts[near])
        return float((depth > self.pen_tol).sum() / len(pts))

    def _penetrates(self, moving: int, pose_m: np.ndarray, fixed: int, pose_f: np.ndarray) -> bool:
        allowed = (
            self.cfg.penetration_frac
            + 1.5 * self.allow[self.group_of[moving], self.group_of[fixed]]
        )
        return self._deep_fraction(moving, pose_m, fixed, pose_f) > allowed

    # -------------------------------------------------------- correct sites
    def _site_targets(self) -> dict[tuple[int, int], list[tuple[int, float]]]:
        """For each (part, connector) the slots it is the best connector for, with the residual.

        Correct placements come from the assembled poses: for each weld pair the
        mating site pair and angle closest to the XML's relative pose define the
        correct connection, even where the sites are off.
        """
        f = self.f
        out: dict[tuple[int, int], list[tuple[int, float]]] = {}
        for i, j in f.welds:
            for a, b in ((i, j), (j, i)):
                best = None
                for sa in self.conn[a]:
                    for sb in self.conn[b]:
                        if not f.sites[sa].mates(f.sites[sb]):
                            continue
                        for ang in self.angles(sa, sb):
                            pose_b = f.parts[a].target @ self.attach_rel(sa, sb, ang)
                            rel = geometry.invert(f.parts[b].target) @ pose_b
                            # point correspondences (not surface distance): a symmetric
                            # part turned onto itself must not win over the intended pair
                            pts = geometry.transform_points(rel, self.samples[b])
                            dev = float(np.linalg.norm(pts - self.samples[b], axis=1).mean())
                            if best is None or dev < best[0] - 1e-12:
                                best = (dev, sa, sb, ang)
                if best is None:
                    continue
                dev, sa, sb, ang = best
                out.setdefault((a, sa), []).append((b, dev))
                if a < b:
                    pa = f.parts[a].target @ f.sites[sa].frame
                    pb = f.parts[b].target @ f.sites[sb].frame
                    self.residuals.append(
                        {
                            "parts": [f.parts[a].name, f.parts[b].name],
                            "sites": [f.sites[sa].name, f.sites[sb].name],
                            "distance": float(np.linalg.norm(pa[:3, 3] - pb[:3, 3])),
                            "up_cosine": float(pa[:3, 2] @ pb[:3, 2]),
                            "deviation": dev,
                        }
                    )
        return out

    # --------------------------------------------------------------- options
    def angles(self, sa: int, sb: int) -> tuple[float, ...]:
        listed = self.f.sites[sa].angles or ()
        return tuple(sorted(set(ANGLES_90) | set(listed)))

    def listed(self, sa: int) -> tuple[float, ...]:
        return self.f.sites[sa].angles or ANGLES_90

    def attach_rel(self, sa: int, sb: int, angle: float, flip_a=False, flip_b=False) -> np.ndarray:
        fa = self.f.sites[sa].frame @ _FLIP if flip_a else self.f.sites[sa].frame
        fb = self.f.sites[sb].frame @ _FLIP if flip_b else self.f.sites[sb].frame
        return fa @ geometry.rot_z(angle) @ geometry.invert(fb)

    def option_list(self, a: int, b: int) -> list[tuple]:
        hit = self._options.get((a, b))
        if hit is None:
            hit = self._options[(a, b)] = list(self.options(a, b))
        return hit

    def options(self, a: int, b: int):
        """Attach options of ``b`` onto ``a``: (site_a, site_b, angle, flip_a, flip_b, family)."""
        sites = self.f.sites
        role_a, role_b = self.roles[a], self.roles[b]
        if (a, b) in self.weld_only:
            yield WELD, WELD, 0.0, False, False, CORRECT
        for sa in self.conn[a]:
            s_a = sites[sa]
            for sb in self.conn[b]:
                s_b = sites[sb]
                if s_a.mates(s_b):
                    for ang in self.angles(sa, sb):
                        yield sa, sb, ang, False, False, WRONG_ANGLE
                elif s_b.partner == s_a.role and s_a.partner != s_b.role:
                    for ang in self.listed(sa):
                        yield sa, sb, ang, False, False, WRONG_SITE
            if s_a.partner == role_b:
                for sb in self.faces[b]:
                    for flip in (False, True):
                        for ang in self.listed(sa):
                            yield sa, sb, ang, False, flip, WRONG_END
        for sa in self.faces[a]:
            for sb in self.conn[b]:
                if sites[sb].partner == role_a:
                    for flip in (False, True):
                        for ang in self.listed(sb):
                            yield sa, sb, ang, flip, False, WRONG_FACE

    def place(self, a: int, ga: int, pa: int, b: int, opt) -> tuple[int, int, bool, str]:
        """Where option ``opt`` puts part ``b`` (attached to ``a`` at placement ``pa``).

        Returns ``(part placed, placement id, at a slot, family)``: a placement that
        lands on a free slot of b's group snaps to it and the slot's own part is
        the one placed (interchangeable parts are one and the same).
        """
        key = (a, pa, b, opt)
        hit = self._attach.get(key)
        if hit is not None:
            return hit
        sa, sb, ang, flip_a, flip_b, family = opt
        gb = self.group_of[b]
        if sa == WELD:
            rel = self.weld_only[(a, b)]
        else:
            rel = self.attach_rel(sa, sb, ang, flip_a, flip_b)
        pose_b = self.part_pose(a, ga, pa) @ rel
        rep_pose = pose_b @ geometry.invert(self.to_rep[b])
        pid = None
        # correct connector at its slot: snap within that connection's own residual
        if self.is_slot(ga, pa) and self.slot_owner[ga][pa] == a and not (flip_a or flip_b):
            for slot_part, residual in self.site_targets.get((a, sa), ()):
                if self.group_of[slot_part] != gb:
                    continue
                k = self.own_slot[slot_part]
                rel = geometry.invert(self.placements[gb][k]) @ rep_pose
                rep = self.rep_of[gb]
                pts = geometry.transform_points(rel, self.samples[rep])
                if self.queries[rep].distance(pts).mean() <= residual + self.same_tol:
                    pid = k
                    break
        if pid is None:
            pid = self.placement_id(gb, rep_pose)
        slot = self.is_slot(gb, pid)
        # interchangeable parts are one and the same: the slot's own part takes it
        part = self.slot_owner[gb][pid] if slot else b
        hit = (part, pid, slot, CORRECT if slot else family)
        self._attach[key] = hit
        return hit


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
    which makes ``exhaustive`` false.
    """
    cfg = config or EnumerationConfig()
    sp = _Space(f, cfg)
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
    for depth in range(1, n):
        nxt: dict[tuple, _Node] = {}
        tried = 0
        for node in layer:
            if tried >= cfg.option_budget:
                exhaustive = False
                break
            placed = node.placed()
            n_wrong = node.n_wrong(sp)
            occupied = {node.assign[c] for c in placed}
            node_key = node.key()
            for a in placed:
                ga, pa = node.assign[a]
                for b in range(n):
                    if node.assign[b] is not None:
                        continue
                    opts = sp.option_list(a, b)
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
                        if any(sp.collides(c, *node.assign[c], part, gb, pid) for c in placed):
                            rejected.add(k)
                            continue
                        step = Attach(a, opt[0], part, opt[1], float(opt[2]), family)
                        nxt[k] = node.with_part(part, gb, pid, family, step)
        found.update(nxt)
        # correct states first, so the option budget never starves the way to completion
        layer = [v for v in nxt.values() if not v.n_wrong(sp)]
        n_correct = len(layer)
        layer += [v for v in nxt.values() if v.n_wrong(sp)]
        if n_correct > cfg.expand_cap_correct or len(layer) - n_correct > cfg.expand_cap:
            exhaustive = False
            layer = _stratified(
                layer, cfg.expand_cap, sp, geometry.rng_for(cfg.seed, f.id, "expand", depth)
            )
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
    return Enumeration(f.id, final, counts, exhaustive, sp.residuals, negatives, sp)


def _key(furniture_id: str, entries) -> str:
    """Canonical key from (group, representative pose) pairs: equal geometry, equal key."""
    parts = []
    for g, q in sorted(entries, key=lambda e: (e[0], tuple(np.round(e[1][:3], 5).ravel() + 0.0))):
        parts.append(f"{g}:" + ",".join(f"{v:.5f}" for v in (np.round(q[:3], 5) + 0.0).ravel()))
    return furniture_id + "|" + ";".join(parts)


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


def _interior(part, query, rng: np.random.Generator, n: int = 64) -> np.ndarray:
    """Up to ``n`` points inside the part, ``(k, 3) float64`` in its frame."""
    lo, hi = part.vertices.min(axis=0), part.vertices.max(axis=0)
    cand = lo + rng.random((8 * n, 3)) * (hi - lo)
    return cand[query.inside(cand)][:n]


@dataclass(frozen=True)
class _Node:
    assign: tuple  # per part: (group, pid) or None
    family: tuple  # per part: family of the attach that placed it
    steps: tuple

    def with_part(self, part, g, pid, family, step):
        assign = list(self.assign)
        assign[part] = (int(g), int(pid))
        fam = list(self.family)
        fam[part] = family
        return _Node(tuple(assign), tuple(fam), self.steps + ((step,) if step else ()))

    def placed(self) -> list[int]:
        return [i for i, a in enumerate(self.assign) if a is not None]

    def wrong(self, sp: _Space) -> list[int]:
        return [i for i, a in enumerate(self.assign) if a is not None and not sp.is_slot(*a)]

    def n_wrong(self, sp: _Space) -> int:
        return len(self.wrong(sp))

    def key(self) -> tuple:
        return tuple(sorted(a for a in self.assign if a is not None))

    def summary(self, sp: _Space) -> _Summary:
        wrong = self.wrong(sp)
        n_placed = sum(a is not None for a in self.assign)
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

    def to_state(self, sp: _Space) -> AssemblyState:
        placed = tuple(self.placed())
        wrong = tuple(self.wrong(sp))
        if wrong:
            kind = MISASSEMBLED
        elif len(placed) == len(self.assign):
            kind = COMPLETE
        else:
            kind = INCOMPLETE
        errors = self._errors(wrong)
        poses = np.stack([sp.part_pose(i, *self.assign[i]) for i in placed])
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


def _node_stratum(node: _Node, sp: _Space) -> tuple:
    wrong = node.wrong(sp)
    fam = sorted({node.family[i] for i in wrong} - {CORRECT})
    return (bool(wrong), fam[0] if fam else "")


def _stratified(layer: list[_Node], cap: int, sp: _Space, rng: np.random.Generator) -> list[_Node]:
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


#: Public name of the attach machinery (placements, options, physics) for other stages,
#: e.g. the RL environment: ``AssemblySpace(furniture, EnumerationConfig())``.
AssemblySpace = _Space
#: Public name of an enumeration node (per part: (group, placement id) or None, the
#: family of the attach that placed it, the attach steps); ``to_state`` gives the
#: dataset's :class:`AssemblyState` (same id for the same geometry).
AssemblyNode = _Node
