"""Assembly physics of one furniture: placements, attach options, interpenetration.

:class:`AssemblySpace` answers the questions both the state enumeration
(:mod:`builder.states`) and the RL environment ask: where does part B go when attached
to placed part A through a site pair at an angle, is that placement one already seen
(equal geometry, interchangeable parts included), is it a target slot, and do two
placed parts interpenetrate. :class:`MemoizedSpace` answers the same with its geometric
tests memoized by relative pose, for long-running users (an RL episode keeps producing
new absolute poses whose relative poses recur).

Attaching part B to placed part A through sites ``s_a`` (on A) and ``s_b`` (on B) at
angle ``theta`` about the site's up axis puts B at ``pose_A @ S_a @ Rz(theta) @ inv(S_b)``.

(Over 600 lines: one concept, the physics of attaching, and its memoized variant, which
must answer exactly as the plain one; keeping them together keeps that visible.)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from builder import geometry
from builder.proximity import SurfaceQuery

if TYPE_CHECKING:
    from builder.states import EnumerationConfig

#: The family of an attach option: correct, or the error family it commits.
CORRECT = "correct"
WRONG_ANGLE, WRONG_SITE, WRONG_FACE, WRONG_END = (
    "wrong_angle",
    "wrong_site",
    "wrong_face",
    "wrong_end",
)
#: The four error families, in the order results list them.
ERROR_FAMILIES = (WRONG_ANGLE, WRONG_SITE, WRONG_FACE, WRONG_END)

ANGLES_90 = (0.0, 90.0, 180.0, 270.0)
#: Site index of an attach along a weld pair that has no mating connectors.
WELD = -1
_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])  # Rx(180): a frame whose up axis points the other way
#: Samples tried first when testing two placements for equality (see same_pose).
_FEW = 32


class AssemblySpace:
    """Placements, attach options and physical checks for one furniture (cached)."""

    def __init__(self, f, cfg: EnumerationConfig):

        self.f, self.cfg = f, cfg
        self.size = f.extent
        self._quantum = 1e-6 * self.size  # memo keys: poses equal to this are one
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
        self._same: dict = {}  # same_pose by relative pose
        self._options: dict = {}
        self._attach: dict = {}
        self._rel: dict = {}
        self._shrunk: dict = {}
        self._corners: dict = {}
        self._partners: dict[int, list[int]] = {}
        self._snap: dict = {}
        self._spheres: dict = {}
        self._local_ball = []
        for p in f.parts:
            lo, hi = p.vertices.min(axis=0), p.vertices.max(axis=0)
            self._local_ball.append(((lo + hi) / 2.0, float(np.linalg.norm(hi - lo)) / 2.0))
        self.conn = {p.index: [] for p in f.parts}
        self.faces = {p.index: [] for p in f.parts}
        for si, s in enumerate(f.sites):
            if s.kind == "connector":
                self.conn[s.part].append(si)
            elif s.landmark in ("top", "bottom"):
                self.faces[s.part].append(si)
        self.roles = [f.role_of(p.index) for p in f.parts]
        self.residuals = []
        self._frames: np.ndarray | None = None  # (n_sites, 4, 4), for _plausible
        self._rz: dict[float, np.ndarray] = {}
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

    def same_pose(self, g: int, rep_pose_a: np.ndarray, rep_pose_b: np.ndarray) -> bool:
        """``deviation(g, a, b) <= same_tol``, first on a few samples: a max over some
        already past the tolerance decides (most near-signature candidates differ)."""
        rep = self.rep_of[g]
        rel = geometry.invert(rep_pose_b) @ rep_pose_a
        # the answer depends on the relative pose only, and the same few recur (a
        # symmetric part turned onto itself from placement after placement)
        key = (rep, self._rel_key(rel))
        hit = self._same.get(key)
        if hit is not None:
            return hit
        few = self.samples[rep][:_FEW]
        hit = True
        if len(self.samples[rep]) > 4 * _FEW:
            pts = geometry.transform_points(rel, few)
            if float(self.queries[rep].distance(pts).max()) > self.same_tol:
                hit = False
        if hit:
            hit = self.deviation(g, rep_pose_a, rep_pose_b) <= self.same_tol
        self._same[key] = hit
        return hit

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

    def _pose_key(self, pose: np.ndarray) -> bytes:
        """A pose's top three rows rounded to 1e-6 of the furniture's size, as a memo key:
        poses reached along different paths differ only by float rounding."""
        return np.round(pose[:3] / self._quantum).astype(np.int64).tobytes()

    def _rel_key(self, rel: np.ndarray) -> bytes:
        """A relative pose as a memo key: rotation to 1e-6, translation to 1e-6 of the
        furniture's size (far below the 1 % tolerances the tests compare with)."""
        q = np.empty(12)
        q[:9] = rel[:3, :3].ravel() * 1e6
        q[9:] = rel[:3, 3] / self._quantum
        return np.round(q).astype(np.int64).tobytes()

    def placement_id(self, g: int, rep_pose: np.ndarray) -> int:
        """Id of an equal existing placement of group ``g``, registering a new one if none."""
        # the same pose reached along another path: no geometry needed
        qkey = (g, self._pose_key(rep_pose))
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
            if self.same_pose(g, rep_pose, self.placements[g][k]):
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
    def sphere(self, part: int, g: int, pid: int) -> np.ndarray:
        """``(4,)``: world centre and radius of a ball holding the part at a placement.

        The ball holds the part's vertex box, so all its probe points: parts whose
        balls are apart cannot interpenetrate, and :meth:`collides` need not look.
        """
        key = (part, g, pid)
        hit = self._spheres.get(key)
        if hit is None:
            c, r = self._local_ball[part]
            pose = self.part_pose(part, g, pid)
            hit = self._spheres[key] = np.append(pose[:3, :3] @ c + pose[:3, 3], r)
        return hit

    def near(self, balls: np.ndarray, part: int, g: int, pid: int) -> np.ndarray:
        """Mask of ``balls`` (``(k, 4)`` from :meth:`sphere`) that may touch the part there."""
        own = self.sphere(part, g, pid)
        gap = np.linalg.norm(balls[:, :3] - own[:3], axis=1) - balls[:, 3] - own[3]
        return gap <= 1e-9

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
        rel = geometry.invert(pose_f) @ pose_m
        lo, hi = self._shrunk_box(fixed)
        # the probe's box corners first: most pairs are apart, and a box holds its points
        # (the margin covers rounding, so the answer is the one the points give)
        corners = geometry.transform_points(rel, self._probe_corners(moving))
        margin = 1e-9 * self.size
        if (corners.max(axis=0) < lo - margin).any() or (corners.min(axis=0) > hi + margin).any():
            return 0.0
        pts = geometry.transform_points(rel, self.probe[moving])
        near = np.all((pts > lo) & (pts < hi), axis=1)
        if not near.any():
            return 0.0
        depth = self.queries[fixed].penetration(pts[near])
        return float((depth > self.pen_tol).sum() / len(pts))

    def _shrunk_box(self, part: int) -> tuple[np.ndarray, np.ndarray]:
        """``(3,), (3,)``: the part's vertex box shrunk by the penetration tolerance."""
        hit = self._shrunk.get(part)
        if hit is None:
            v = self.f.parts[part].vertices
            hit = self._shrunk[part] = (v.min(axis=0) + self.pen_tol, v.max(axis=0) - self.pen_tol)
        return hit

    def _probe_corners(self, part: int) -> np.ndarray:
        """``(8, 3) float64``: corners of the box of the part's probe points."""
        hit = self._corners.get(part)
        if hit is None:
            lo, hi = self.probe[part].min(axis=0), self.probe[part].max(axis=0)
            hit = self._corners[part] = np.array(
                [[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)]
            )
        return hit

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
                cands = [
                    (sa, sb, ang)
                    for sa in self.conn[a]
                    for sb in self.conn[b]
                    if f.sites[sa].mates(f.sites[sb])
                    for ang in self.angles(sa, sb)
                ]
                best = None
                for sa, sb, ang in self._plausible(a, b, cands):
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

    def _plausible(self, a: int, b: int, cands: list[tuple]) -> list[tuple]:
        """The candidates (same order) that may be the closest connection of ``b`` onto ``a``.

        A hub part with k connectors has k candidates per weld, so trying all of them
        is quadratic in the part count. The mean point distance is at least the
        distance its sample centroid moves (triangle inequality), so candidates whose
        centroid moves more than the exact distance of the most promising one (plus a
        1e-9 m margin, far above the 1e-12 tie rule) cannot win; the survivors go
        through the exact test in their original order, which keeps every result.
        """
        if len(cands) <= 16:
            return cands
        f = self.f
        if self._frames is None:  # every site frame and its inverse, once
            self._frames = np.stack([s.frame for s in f.sites])
            inv = np.zeros_like(self._frames)
            rt = np.transpose(self._frames[:, :3, :3], (0, 2, 1))
            inv[:, :3, :3] = rt
            inv[:, :3, 3] = -(rt @ self._frames[:, :3, 3, None])[:, :, 0]
            inv[:, 3, 3] = 1.0
            self._inv_frames = inv
        c = self.samples[b].mean(axis=0)
        sa_i, sb_i, angs = (np.array(x) for x in zip(*cands, strict=True))
        for ang in set(angs.tolist()) - set(self._rz):
            self._rz[ang] = geometry.rot_z(ang)
        fa, fb = self._frames[sa_i], self._inv_frames[sb_i]
        rz = np.stack([self._rz[ang] for ang in angs.tolist()])
        base = geometry.invert(f.parts[b].target) @ f.parts[a].target
        rel = base @ fa @ rz @ fb  # (k, 4, 4)
        lower = np.linalg.norm(rel[:, :3, :3] @ c + rel[:, :3, 3] - c, axis=1)
        k0 = int(np.argmin(lower))
        sa, sb, ang = cands[k0]
        pose = geometry.invert(f.parts[b].target) @ (
            f.parts[a].target @ self.attach_rel(sa, sb, ang)
        )
        pts = geometry.transform_points(pose, self.samples[b])
        bound = float(np.linalg.norm(pts - self.samples[b], axis=1).mean())
        return [cand for cand, lb in zip(cands, lower, strict=True) if lb <= bound + 1e-9]

    # --------------------------------------------------------------- options
    def angles(self, sa: int, sb: int) -> tuple[float, ...]:
        listed = self.f.sites[sa].angles or ()
        return tuple(sorted(set(ANGLES_90) | set(listed)))

    def listed(self, sa: int) -> tuple[float, ...]:
        return self.f.sites[sa].angles or ANGLES_90

    def attach_rel(self, sa: int, sb: int, angle: float, flip_a=False, flip_b=False) -> np.ndarray:
        """``(4, 4) float64``: pose of b relative to a for one option (memoized: read only)."""
        key = (sa, sb, angle, flip_a, flip_b)
        hit = self._rel.get(key)
        if hit is None:
            fa = self.f.sites[sa].frame @ _FLIP if flip_a else self.f.sites[sa].frame
            fb = self.f.sites[sb].frame @ _FLIP if flip_b else self.f.sites[sb].frame
            hit = self._rel[key] = fa @ geometry.rot_z(angle) @ geometry.invert(fb)
        return hit

    def partners(self, a: int) -> list[int]:
        """Parts ``b`` (ascending) with at least one attach option onto ``a``."""
        hit = self._partners.get(a)
        if hit is None:
            hit = self._partners[a] = [
                b for b in range(self.f.n_parts) if b != a and self.option_list(a, b)
            ]
        return hit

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
            # interchangeable parts reach the same pose through the same site: look once
            qkey = (a, sa, gb, self._pose_key(rep_pose))
            if qkey in self._snap:
                pid = self._snap[qkey]
            else:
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
                self._snap[qkey] = pid
        if pid is None:
            pid = self.placement_id(gb, rep_pose)
        slot = self.is_slot(gb, pid)
        # interchangeable parts are one and the same: the slot's own part takes it
        part = self.slot_owner[gb][pid] if slot else b
        hit = (part, pid, slot, CORRECT if slot else family)
        self._attach[key] = hit
        return hit


def _interior(part, query, rng: np.random.Generator, n: int = 64) -> np.ndarray:
    """Up to ``n`` points inside the part, ``(k, 3) float64`` in its frame."""
    lo, hi = part.vertices.min(axis=0), part.vertices.max(axis=0)
    cand = lo + rng.random((8 * n, 3)) * (hi - lo)
    return cand[query.inside(cand)][:n]


class MemoizedSpace(AssemblySpace):
    """:class:`AssemblySpace` with its two geometric tests memoized by
    relative pose.

    Both depend only on the pose of one part relative to the other (surface deviation
    between two placements of a group; penetration of one part into another), and an
    episode keeps producing new absolute poses whose relative poses recur (a part
    attached the same way to a part placed somewhere new). Relative poses are keyed
    at 1e-6 of the furniture size (and 1e-6 in rotation), far below the 1 % tolerances
    the tests are compared with, so the answers are the dataset's.
    """

    def __init__(self, f, cfg):
        self._rel_dev: dict = {}
        self._rel_deep: dict = {}
        self._boxes: dict = {}
        self._balls: dict = {}
        self._poses: dict = {}
        self._grids: dict = {}
        super().__init__(f, cfg)
        # bounding balls of the probes and tolerance-shrunk boxes, for a vectorized
        # pre-test of many placements against one part (see clear_of)
        for p in f.parts:
            self._box(p.index)
            self._ball(p.index)
        lo = np.stack([self._boxes[i][0] for i in range(f.n_parts)])
        hi = np.stack([self._boxes[i][1] for i in range(f.n_parts)])
        self._bc, self._bh = (lo + hi) / 2.0, (hi - lo) / 2.0  # may be < 0: an empty box
        plo = np.stack([self.probe[i].min(axis=0) for i in range(f.n_parts)])
        phi = np.stack([self.probe[i].max(axis=0) for i in range(f.n_parts)])
        self._pc, self._ph = (plo + phi) / 2.0, (phi - plo) / 2.0

    def collides(self, a, ga, pa, b, gb, pb) -> bool:
        """As :meth:`AssemblySpace.collides`, with memoized part poses."""
        key = (ga, pa, gb, pb) if (ga, pa) <= (gb, pb) else (gb, pb, ga, pa)
        hit = self._collide.get(key)
        if hit is None:
            pose_a, pose_b = self.pose(a, ga, pa), self.pose(b, gb, pb)
            hit = self._penetrates(b, pose_b, a, pose_a) or self._penetrates(a, pose_a, b, pose_b)
            self._collide[key] = hit
        return hit

    def _placement_id(self, g: int, rep_pose: np.ndarray) -> int:
        """As :meth:`AssemblySpace._placement_id` (the lowest-numbered equal placement, else
        a new one), with the signature candidates found in a grid of centroids (cells of
        the tolerance) instead of a scan over every placement, which grows all episode."""
        grid, sigs = self._grid(g)
        sig = self._signature(g, rep_pose)
        tol = self.same_tol
        cell = np.floor(sig[:3] / tol).astype(np.int64)
        near = []
        for c in (cell + _NEIGHBOURS).tolist():
            hit = grid.get(tuple(c))
            if hit:
                near += hit
        sigma = float(np.sqrt(self.f.parts[self.rep_of[g]].moments[1].max()))
        for k in sorted(near):
            other = sigs[k]
            if (np.linalg.norm(other[:3] - sig[:3]) <= tol
                    and np.linalg.norm(other[3:] - sig[3:]) <= 3.0 * tol * sigma
                    and self.same_pose(g, rep_pose, self.placements[g][k])):
                return int(k)
        self.placements[g].append(rep_pose)
        k = len(self.placements[g]) - 1
        sigs.append(sig)
        grid.setdefault(tuple(cell.tolist()), []).append(k)
        return k

    def _grid(self, g: int):
        hit = self._grids.get(g)
        if hit is None:  # the slots, on first use
            grid: dict = {}
            sigs = [self._signature(g, q) for q in self.placements[g]]
            for k, sig in enumerate(sigs):
                cell = tuple(np.floor(sig[:3] / self.same_tol).astype(np.int64).tolist())
                grid.setdefault(cell, []).append(k)
            hit = self._grids[g] = (grid, sigs)
        return hit

    def pose(self, part: int, g: int, pid: int) -> np.ndarray:
        """:meth:`part_pose`, memoized (placements never change once registered)."""
        key = (part, g, pid)
        hit = self._poses.get(key)
        if hit is None:
            hit = self._poses[key] = self.part_pose(part, g, pid)
        return hit

    def clear_of(self, parts, poses: np.ndarray, fixed: int, pose_f: np.ndarray) -> np.ndarray:
        """``(k,) bool``: placements that certainly do not interpenetrate ``fixed``.

        True where, both ways, the moving part's probe box (the box around its probe
        points) is separated from the other part's tolerance-shrunk box (a separating
        axis test); then :meth:`collides` finds no probe point in the box either way
        and answers False. The others need :meth:`collides`.

        Parameters
        ----------
        parts : (k,) int
        poses : (k, 4, 4) float64
        fixed : int
        pose_f : (4, 4) float64
        """
        parts = np.asarray(parts, dtype=np.int64)
        inv_f = geometry.invert(pose_f)
        rel1 = np.einsum("ij,kjl->kil", inv_f, poses)  # part k in the fixed frame
        rel2 = np.linalg.inv(rel1)  # the fixed part in part k's frame
        far1 = _separated(self._bc[fixed], self._bh[fixed], rel1, self._pc[parts],
                          self._ph[parts])
        far2 = _separated(self._bc[parts], self._bh[parts], rel2, self._pc[fixed][None],
                          self._ph[fixed][None])
        return far1 & far2

    def _box(self, part: int):
        box = self._boxes.get(part)
        if box is None:
            v = self.f.parts[part].vertices
            box = self._boxes[part] = (v.min(axis=0) + self.pen_tol, v.max(axis=0) - self.pen_tol)
        return box

    def _ball(self, part: int):
        ball = self._balls.get(part)
        if ball is None:
            pr = self.probe[part]
            c = (pr.min(axis=0) + pr.max(axis=0)) / 2.0
            ball = self._balls[part] = (c, float(np.linalg.norm(pr - c, axis=1).max()))
        return ball

    def deviation(self, g, rep_pose_a, rep_pose_b) -> float:
        rel = geometry.invert(rep_pose_b) @ rep_pose_a
        key = (g, self._rel_key(rel))
        hit = self._rel_dev.get(key)
        if hit is None:
            hit = self._rel_dev[key] = super().deviation(g, rep_pose_a, rep_pose_b)
        return hit

    def same_pose(self, g, rep_pose_a, rep_pose_b) -> bool:
        # the memoized deviation first: the environment meets the same relative poses again
        return self.deviation(g, rep_pose_a, rep_pose_b) <= self.same_tol

    def _deep_fraction(self, moving, pose_m, fixed, pose_f) -> float:
        """As :meth:`AssemblySpace._deep_fraction`, with the fixed part's box cached and
        a bounding-sphere test first (no probe point can be in the box: 0, exactly as
        the box filter would find)."""
        rel = geometry.invert(pose_f) @ pose_m
        key = (moving, fixed, self._rel_key(rel))
        hit = self._rel_deep.get(key)
        if hit is not None:
            return hit
        lo, hi = self._box(fixed)
        ball = self._ball(moving)
        centre = rel[:3, :3] @ ball[0] + rel[:3, 3]
        gap = np.maximum(lo - centre, 0.0) + np.maximum(centre - hi, 0.0)
        if float(np.linalg.norm(gap)) > ball[1]:
            hit = 0.0
        else:
            pts = geometry.transform_points(rel, self.probe[moving])
            near = np.all((pts > lo) & (pts < hi), axis=1)
            if not near.any():
                hit = 0.0
            else:
                depth = self.queries[fixed].penetration(pts[near])
                hit = float((depth > self.pen_tol).sum() / len(pts))
        self._rel_deep[key] = hit
        return hit


#: The 27 grid cells around (and including) a cell.
_NEIGHBOURS = np.array(list(np.ndindex(3, 3, 3)), dtype=np.int64) - 1


def _separated(ca, ha, rel, cb, hb) -> np.ndarray:
    """``(k,) bool``: boxes A (axis-aligned, centre ``ca (3,)`` or ``(k, 3)``, half sizes
    ``ha``) and B_k (centre ``cb``, half sizes ``hb`` in its own frame, posed by
    ``rel (k, 4, 4)`` in A's frame) are disjoint by the separating-axis test
    (Gottschalk's 15 axes). An empty A (a half size < 0) is disjoint from everything.
    """
    r = rel[:, :3, :3]
    t = np.einsum("kij,kj->ki", r, np.broadcast_to(cb, (len(r), 3))) + rel[:, :3, 3] - ca
    ha = np.broadcast_to(ha, t.shape)
    hb = np.broadcast_to(hb, t.shape)
    ar = np.abs(r) + 1e-9  # slack: parallel edges must not separate by round-off
    sep = np.any(ha < 0, axis=1)
    # A's axes, then B's
    sep |= np.any(np.abs(t) > ha + np.einsum("kij,kj->ki", ar, hb), axis=1)
    tb = np.einsum("kij,ki->kj", r, t)
    sep |= np.any(np.abs(tb) > np.einsum("kij,ki->kj", ar, ha) + hb, axis=1)
    # the nine edge-edge axes A_i x B_j
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            lhs = np.abs(t[:, i2] * r[:, i1, j] - t[:, i1] * r[:, i2, j])
            rhs = (ha[:, i1] * ar[:, i2, j] + ha[:, i2] * ar[:, i1, j]
                   + hb[:, j1] * ar[:, i, j2] + hb[:, j2] * ar[:, i, j1])
            sep |= lhs > rhs
    return sep
