"""How hard a negative pair is, measured from the meshes: outline IoU, line F1, chamfer.

For a negative pair (drawing of furniture F at azimuth ``a``, cloud of state S):

``outline_iou``
    IoU of the filled outer contours of S's own line drawing at ``a`` and of F's
    drawing at ``a`` (the positive's): what a silhouette comparison can see.
``line_f1``
    F1 of the two drawings' line pixels, a pixel matching when the other drawing has
    a line pixel within :data:`TOL_PX` (precision over S's lines, recall over F's,
    by distance transforms): what the lines can see.
``chamfer``
    Symmetric mean nearest-neighbour distance between S's cloud and F's complete
    cloud (:data:`CHAMFER_POINTS` of each), relative to the complete cloud's
    bounding-box diagonal.

Tiers (thresholds in :class:`builder.versions.VersionConfig`): ``subtle`` negatives
have ``outline_iou >= subtle_outline_iou`` and ``line_f1 <= subtle_line_f1`` (the
outline can't see the difference, the lines can); ``ambiguous`` ones have
``line_f1 >= ambiguous_line_f1`` (the drawing at that azimuth can't see it).

:class:`Miner` finds subtle negatives on purpose among all enumerated states, the
ones the cap dropped included: a cheap outline test at :data:`CHEAP_RES` px
(projected triangles, filled) picks candidates, and only those get a full drawing.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from builder import camera, render
from builder.cache import LRUCache

#: Grey level below which a pixel is ink (the drawings are antialiased).
INK = 200
#: Line pixels within this distance (pixels) match.
TOL_PX = 2.0
#: Points of each cloud used for the chamfer distance (a uniform subset: they are random).
CHAMFER_POINTS = 512
#: Resolution of the cheap outline test of the miner.
CHEAP_RES = 64
#: A candidate goes on to the full drawing when its cheap outline IoU reaches the
#: subtle threshold minus this (the cheap mask is only an estimate of the drawing's).
CHEAP_SLACK = 0.04

#: Where speed is all that matters (the ceiling baseline; versions from 1.2.0 / 2.2.0 via
#: ``VersionConfig.render_merge_faces``): states of at most this many triangles are drawn
#: from one Embree scene of the posed triangles, larger ones from per-part scenes
#: (:meth:`builder.render.LineRenderer.posed`). Measured: 4.4 -> 2.5 ms a drawing for
#: 130-230 triangle generated furniture, slower than per-part past ~5,000 (a 9,130
#: triangle chair: 10.9 -> 18.0 ms).
MERGE_FACES = 4096

#: Bytes of projected part hulls the cheap outline keeps per furniture (~100 bytes each).
HULLS_2D_BYTES = 8 << 20

_CLOSE = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


def line_mask(image: np.ndarray) -> np.ndarray:
    """``(s, s) bool`` line pixels of a drawing ``(s, s) uint8``."""
    return np.asarray(image) < INK


def fill_outer(mask: np.ndarray) -> np.ndarray:
    """``(s, s) bool``: the outer contours of a mask, filled (holes included)."""
    m = np.ascontiguousarray(mask, dtype=np.uint8) * 255
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros_like(m)
    cv2.drawContours(out, contours, -1, 255, thickness=cv2.FILLED)
    return out > 0


def outline_mask(image: np.ndarray) -> np.ndarray:
    """``(s, s) bool``: a drawing's filled outer contours (lines closed by 3 px first,
    as :mod:`baselines.silhouette` does, so antialiasing gaps don't open the outline)."""
    lines = line_mask(image).astype(np.uint8) * 255
    return fill_outer(cv2.morphologyEx(lines, cv2.MORPH_CLOSE, _CLOSE))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = int(np.count_nonzero(a | b))
    return float(np.count_nonzero(a & b) / union) if union else 1.0


def distance_to_lines(lines: np.ndarray) -> np.ndarray:
    """``(s, s) float32``: distance (px) of every pixel to the nearest line pixel."""
    return cv2.distanceTransform((~lines).astype(np.uint8), cv2.DIST_L2, 3)


#: The pixel offsets :func:`distance_to_lines` puts within :data:`TOL_PX` (its 3x3
#: chamfer metric: 0.955 a step, 1.3693 a diagonal): the L1 ball of radius 2.
NEAR_KERNEL = np.array(
    [[0, 0, 1, 0, 0], [0, 1, 1, 1, 0], [1, 1, 1, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0]],
    dtype=np.uint8,
)


def near_lines(lines: np.ndarray) -> np.ndarray:
    """``(s, s) bool``: pixels within :data:`TOL_PX` of a line, ``distance_to_lines(lines)
    <= TOL_PX`` exactly, by one dilation (13x faster than the transform)."""
    return cv2.dilate(np.ascontiguousarray(lines, dtype=np.uint8), NEAR_KERNEL) > 0


class Drawing:
    """A drawing's masks, computed once: ``lines``, ``outline``, ``near`` (bool; pixels
    within :data:`TOL_PX` of a line) and, when asked for, ``dist``."""

    __slots__ = ("lines", "outline", "near", "_dist")

    def __init__(self, lines: np.ndarray, outline: np.ndarray, near: np.ndarray | None = None):
        self.lines, self.outline = lines, outline
        self.near = near_lines(lines) if near is None else near
        self._dist = None

    @property
    def dist(self) -> np.ndarray:
        """``(s, s) float32``: :func:`distance_to_lines` of the lines (computed on first use)."""
        if self._dist is None:
            self._dist = distance_to_lines(self.lines)
        return self._dist

    @classmethod
    def of(cls, image: np.ndarray) -> Drawing:
        return cls(line_mask(image), outline_mask(image))

    def within(self, tol: float) -> np.ndarray:
        """``(s, s) bool``: pixels within ``tol`` px of a line."""
        return self.near if tol == TOL_PX else self.dist <= tol


@dataclass(frozen=True)
class PackedDrawing:
    """A drawing's masks bit-packed, for comparisons held by the thousand.

    ``lines``, ``outline`` and ``near`` (pixels within :data:`TOL_PX` of a line) are
    ``(s * s / 8,) uint8`` (:func:`numpy.packbits`): 24 kB a 256 px drawing instead of
    :class:`Drawing`'s 384 kB. :func:`compare_packed` gives :func:`compare`'s floats
    exactly (the same integer counts, the same divisions).
    """

    lines: np.ndarray
    outline: np.ndarray
    near: np.ndarray
    n_lines: int

    @classmethod
    def of(cls, drawing: np.ndarray | Drawing) -> PackedDrawing:
        d = drawing if isinstance(drawing, Drawing) else Drawing.of(drawing)
        return cls(
            np.packbits(d.lines, axis=None), np.packbits(d.outline, axis=None),
            np.packbits(d.near, axis=None), int(np.count_nonzero(d.lines)),
        )


def _count(bits: np.ndarray) -> int:
    return int(np.bitwise_count(bits).sum(dtype=np.int64))


def compare_packed(negative: PackedDrawing, positive: PackedDrawing) -> tuple[float, float]:
    """``(outline_iou, line_f1)`` of two packed drawings: :func:`compare` at :data:`TOL_PX`."""
    a, b = negative, positive
    union = _count(a.outline | b.outline)
    o = _count(a.outline & b.outline) / union if union else 1.0
    na, nb = a.n_lines, b.n_lines
    if na == 0 and nb == 0:
        return float(o), 1.0
    if na == 0 or nb == 0:
        return float(o), 0.0
    precision = _count(a.lines & b.near) / na
    recall = _count(b.lines & a.near) / nb
    f1 = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    return float(o), float(f1)


def line_f1_masks(a: Drawing, b: Drawing, tol: float = TOL_PX) -> float:
    """F1 of ``a``'s lines against ``b``'s (symmetric); 1.0 when both are empty."""
    na, nb = int(np.count_nonzero(a.lines)), int(np.count_nonzero(b.lines))
    if na == 0 and nb == 0:
        return 1.0
    if na == 0 or nb == 0:
        return 0.0
    # counts over counts: the floats of the masked means, without the masked copies
    precision = np.count_nonzero(b.within(tol) & a.lines) / na
    recall = np.count_nonzero(a.within(tol) & b.lines) / nb
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


def distance_and_recall(lines: np.ndarray, goal: Drawing,
                        tol: float = TOL_PX) -> tuple[float, float]:
    """How drawn ``lines`` ``(s, s) bool`` stray from a ``goal`` drawing and cover it.

    Returns
    -------
    distance : float
        Mean distance (px) from the lines' pixels to the goal's nearest line pixel; 0.0
        when there are no lines, ``inf`` when there are and the goal has none (there is
        no line to be near: the transform would give float32's largest value, whose
        mean overflows).
    recall : float
        Share of the goal's line pixels within ``tol`` px of the lines; 0.0 when the
        goal has none.
    """
    n = int(np.count_nonzero(goal.lines))
    if not n:
        return (float("inf") if np.any(lines) else 0.0), 0.0
    d = goal.dist[lines]
    distance = float(d.mean()) if d.size else 0.0
    near = near_lines(lines) if tol == TOL_PX else distance_to_lines(lines) <= tol
    # counts over counts, as line_f1_masks takes its recall
    return distance, np.count_nonzero(near & goal.lines) / n


def compare(negative: np.ndarray | Drawing, positive: np.ndarray | Drawing) -> tuple[float, float]:
    """``(outline_iou, line_f1)`` of two drawings (images ``(s, s) uint8`` or :class:`Drawing`)."""
    a = negative if isinstance(negative, Drawing) else Drawing.of(negative)
    b = positive if isinstance(positive, Drawing) else Drawing.of(positive)
    return iou(a.outline, b.outline), line_f1_masks(a, b)


def outline_iou(negative: np.ndarray, positive: np.ndarray) -> float:
    """IoU of two drawings' filled outer contours."""
    return compare(negative, positive)[0]


def line_f1(negative: np.ndarray, positive: np.ndarray) -> float:
    """F1 of two drawings' line pixels matched within :data:`TOL_PX`."""
    return compare(negative, positive)[1]


def chamfer(points: np.ndarray, reference: np.ndarray) -> float:
    """Symmetric mean nearest-neighbour distance, relative to ``reference``'s bbox diagonal.

    Parameters
    ----------
    points, reference : (n, 3) float
        Clouds; the first :data:`CHAMFER_POINTS` of each are used.
    """
    return ChamferReference(reference)(points)


class ChamferReference:
    """One reference cloud for many :func:`chamfer` distances: its subset, size and k-d
    tree built once (a unit measures hundreds of negatives against its complete cloud).

    Parameters
    ----------
    reference : (n, 3) float
    """

    def __init__(self, reference: np.ndarray):
        self.q = np.asarray(reference, dtype=np.float64)[:CHAMFER_POINTS]
        self.size = float(np.linalg.norm(self.q.max(axis=0) - self.q.min(axis=0))) or 1.0
        self.tree = cKDTree(self.q)

    def __call__(self, points: np.ndarray) -> float:
        """:func:`chamfer` of ``points : (n, 3) float`` against the reference."""
        p = np.asarray(points, dtype=np.float64)[:CHAMFER_POINTS]
        d_pq = self.tree.query(p)[0].mean()
        d_qp = cKDTree(p).query(self.q)[0].mean()
        return float((d_pq + d_qp) / 2.0 / self.size)


@dataclass(frozen=True)
class Tiers:
    """Tier thresholds (a version freezes them)."""

    subtle_outline_iou: float = 0.9
    subtle_line_f1: float = 0.9
    ambiguous_line_f1: float = 0.98

    def subtle(self, outline_iou: float, line_f1: float) -> bool:
        return bool(outline_iou >= self.subtle_outline_iou and line_f1 <= self.subtle_line_f1)

    def ambiguous(self, line_f1: float) -> bool:
        return bool(line_f1 >= self.ambiguous_line_f1)


# ---------------------------------------------------------------- drawing states
class StateDrawer:
    """Line drawings and cheap outlines of any state of one furniture.

    The parts' edge analysis is done once (:meth:`builder.render.LineRenderer.prepare`);
    a state then costs an Embree scene build and its views.
    """

    def __init__(self, furniture, size: int = camera.SIZE, merge_faces: int = 0,
                 world_parts: bool = False):

        self.f = furniture
        self.size = int(size)
        self.merge_faces = int(merge_faces)
        self.world_parts = bool(world_parts)
        self._render = render
        self._prepared = render.LineRenderer.prepare(
            [(p.vertices, p.faces) for p in furniture.parts], furniture.id
        )
        self._cams = {}
        self._hulls2d = LRUCache(HULLS_2D_BYTES)

    def camera(self, az: float, size: int) -> camera.Camera:
        """The view protocol's camera at azimuth ``az`` (degrees), ``size`` px: one
        object per (azimuth, size), so its eye and rotation are computed once."""
        key = (float(az), int(size))
        if key not in self._cams:
            self._cams[key] = camera.Camera(float(az), size=int(size))
        return self._cams[key]

    def _transforms(self, poses: dict) -> dict:
        norm = self.f.normalization
        return {i: norm @ np.asarray(p, dtype=np.float64) for i, p in poses.items()}

    def renderer(self, poses: dict):
        """A :class:`~builder.render.LineRenderer` of the state (part index -> pose)."""
        return self._render.LineRenderer.posed(
            self._prepared, self._transforms(poses), self.f.id, merge_faces=self.merge_faces,
            world_parts=self.world_parts,
        )

    def cheap_outline(self, poses: dict, azimuth: float, res: int = CHEAP_RES) -> np.ndarray:
        """``(res, res) bool``: the union of the parts' projected convex hulls, filled.

        An estimate of the drawing's filled outline (parts are mostly convex), a few
        microseconds per part.
        """
        img = np.zeros((res, res), np.uint8)
        for i, p in poses.items():
            pose = np.asarray(p, dtype=np.float64)
            # a part's projected hull depends on its pose and the view only; the miner
            # meets the same part poses in state after state
            key = (int(i), pose.tobytes(), float(azimuth), int(res))
            hull = self._hulls2d.get(key)
            if hull is None:
                t = self.f.normalization @ pose
                v = self._hull_points(int(i)) @ t[:3, :3].T + t[:3, 3]
                uv, _ = self.camera(azimuth, res).project(v)
                hull = cv2.convexHull(np.rint((uv - 0.5) * 16).astype(np.int32))
                self._hulls2d.put(key, hull)
            cv2.fillConvexPoly(img, hull, 255, lineType=cv2.LINE_8, shift=4)
        return fill_outer(img > 0)

    def _hull_points(self, i: int) -> np.ndarray:
        """``(k, 3) float64``: the vertices of part ``i``'s convex hull (cached)."""
        if not hasattr(self, "_hulls"):
            self._hulls = {}
        if i not in self._hulls:

            v = np.asarray(self.f.parts[i].vertices, dtype=np.float64)
            try:
                self._hulls[i] = v[ConvexHull(v).vertices]
            except (QhullError, ValueError):  # flat or tiny part: all its vertices
                self._hulls[i] = v
        return self._hulls[i]


# ------------------------------------------------------------------------ mining
@dataclass
class Mined:
    """A mined subtle negative: a state (``node`` index into the pool) at a view."""

    pool_index: int
    view_index: int
    outline_iou: float
    line_f1: float


def stratum(summary) -> tuple:
    """Mining strata: incomplete states, and misassembled ones by error family."""
    if summary.kind == "incomplete":
        return ("incomplete", "")
    return ("misassembled", summary.errors[0] if summary.errors else "")


def mine_subtle(
    drawer: StateDrawer,
    pool: list,
    to_poses,
    views: list[float],
    reference: dict,
    cheap_reference: dict,
    *,
    quota: int,
    tiers: Tiers,
    rng: np.random.Generator,
    max_candidates: int,
    azimuths_per_state: int,
    views_per_state: int = 2,
    stop_after: int = 0,
    min_rate: float = 0.0,
    cheap_slack: float = CHEAP_SLACK,
) -> list[Mined]:
    """Up to ``quota`` subtle (state, view) negatives, spread evenly over :func:`stratum`.

    Parameters
    ----------
    pool : list of summaries (``kind``, ``errors``)
        Every enumerated negative state.
    to_poses : callable
        ``to_poses(pool_index) -> {part: (4, 4) pose}``.
    views : list of float
        The drawn furniture's view azimuths (a mined pair shows one of them).
    reference, cheap_reference : dict
        View index -> :class:`Drawing` of the complete state / its cheap outline.
    max_candidates : int
        States tried at most (each at ``azimuths_per_state`` random views, at most
        ``views_per_state`` of them kept).
    stop_after, min_rate : int, float
        Give up once ``stop_after`` states (> 0) were tried and fewer than
        ``min_rate`` subtle negatives per state tried were found: a furniture with
        nothing inside its outline (a stool, a table) would otherwise spend its whole
        ``max_candidates`` on a handful.
    cheap_slack : float
        A view is drawn in full when its cheap outline IoU is at least the subtle
        outline threshold minus this.
    """
    if quota <= 0 or not pool or not views:
        return []
    strata: dict[tuple, list[int]] = {}
    for i, s in enumerate(pool):
        strata.setdefault(stratum(s), []).append(i)
    keys = sorted(strata)
    # each stratum in a random order; round-robin over strata, so families share the quota
    # near-complete states first (a state missing many parts never keeps the outline),
    # random within; popped from the end
    queues = {}
    for k in keys:
        idx = np.asarray(strata[k])
        missing = np.array([-pool[i].n_placed for i in idx])
        queues[k] = list(idx[np.lexsort((rng.random(len(idx)), missing))][::-1])
    share = {k: -(-quota // len(keys)) for k in keys}
    found: list[Mined] = []
    got = dict.fromkeys(keys, 0)
    tried = 0
    cheap_min = tiers.subtle_outline_iou - cheap_slack
    while len(found) < quota and tried < max_candidates:
        active = [k for k in keys if queues[k] and got[k] < share[k]]
        if not active:
            # every stratum at its share or empty: let the others take the rest
            active = [k for k in keys if queues[k]]
            if not active:
                break
            for k in active:
                share[k] = quota
        if stop_after > 0 and tried >= stop_after and len(found) < min_rate * tried:
            break
        for k in active:
            if len(found) >= quota or tried >= max_candidates:
                break
            idx = int(queues[k].pop())
            tried += 1
            poses = to_poses(idx)
            n_az = min(azimuths_per_state, len(views))
            picks = rng.choice(len(views), size=n_az, replace=False)
            cheap = [(iou(drawer.cheap_outline(poses, views[v]), cheap_reference[v]), int(v))
                     for v in picks]
            cheap = [c for c in cheap if c[0] >= cheap_min]
            if not cheap:
                continue
            renderer = drawer.renderer(poses)
            # the view with the cheap outline closest to the complete's first
            for _, v in sorted(cheap, key=lambda c: (-c[0], c[1])):
                img = renderer.render(drawer.camera(views[v], drawer.size))
                o, lf = compare(img, reference[v])
                if tiers.subtle(o, lf):
                    found.append(Mined(idx, v, o, lf))
                    got[k] += 1
                    if len(found) >= quota or sum(m.pool_index == idx for m in found[-4:]) >= (
                        views_per_state
                    ):
                        break
    return found
