"""IKEA-manual-like line drawings: feature edges with exact hidden-line removal, on the CPU.

How a view is drawn (:meth:`LineRenderer.render`):

1. **Feature edges in object space.** Per part, once per scene: creases (the
   dihedral angle between the two faces' normals above ``crease_deg``, so the
   facets of a tessellated curved surface give no lines), open boundaries and
   non-manifold edges. Per view: silhouettes, the edges between a front- and a
   back-facing face. Every part's own edges are drawn, so a part in front of
   another shows its outline against it and the lines where parts meet appear.
   Creases between two back faces of a closed part are culled without a ray.
2. **Visibility by ray casting.** Each candidate edge is sampled about every
   ``step_px`` pixels; a sample is visible iff the segment from the eye to it hits
   no triangle (an Embree occlusion query on one scene of every part, built once
   and reused for every azimuth). Where visibility changes along an edge the
   transition is bisected, so lines end where the occluding outline is.
3. **Strokes.** Runs of visible samples become straight segments drawn with
   ``cv2.polylines(..., cv2.LINE_AA)``, ``line_px`` wide. Samples of silhouettes
   and boundaries whose outward side shows background (a probe ray just outside
   misses everything; on open parts any feature edge, probed on both sides) form
   the outer contour, which gets a second stroke shifted outwards so it reads
   ``contour_px`` wide while the inside of thin parts stays white.

The camera is :class:`builder.camera.Camera` (the view protocol); the scene is in
the furniture's normalized frame (:attr:`Furniture.normalization`).

(Over 600 lines: one algorithm, the hidden-line renderer, with its per-part edge
preparation that the difficulty measures and the ceiling baseline reuse.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from embreex import mesh_construction, rtcore, rtcore_scene
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from builder import geometry
from builder.cache import LRUCache
from builder.camera import SIZE, Camera
from builder.errors import ConfigError, FurnitureError
from builder.store import atomic_write_bytes

# edge kinds
_SMOOTH, _CREASE, _BOUNDARY, _NONMANIFOLD = 0, 1, 2, 3

#: cv2 sub-pixel bits for stroke coordinates (1/16 px).
_SHIFT = 4

#: The process's Embree device (made on first use: see :meth:`LineRenderer._embree`).
_DEVICE = None


@dataclass(frozen=True)
class LineStyle:
    """Style knobs of the drawings.

    Attributes
    ----------
    crease_deg : float
        Dihedral angle (degrees between face normals) above which an edge is a
        crease. 35 keeps the facets of tessellated cylinders (about 10-20 deg
        apart in the IKEA models) free of lines while boxes keep every edge.
    line_px : int
        Width of inner lines, pixels.
    contour_px : float
        Width of the outer contour, pixels (IKEA manuals draw it heavier): a second
        stroke shifted outwards by ``contour_px - line_px``; equal to ``line_px``
        for a uniform style.
    step_px : float
        Spacing of visibility samples along an edge, pixels.
    min_feature_px : float
        Connected sets of feature edges (creases, boundaries) smaller than this (3D
        bounding-box diagonal, in pixels at the furniture's centre) are dropped: the
        small bumps and seams of the meshes would draw as specks.
    """

    crease_deg: float = 35.0
    line_px: int = 1
    contour_px: float = 1.75
    step_px: float = 1.0
    min_feature_px: float = 2.0

    def check(self) -> None:
        if not 0.0 < self.crease_deg < 180.0:
            raise ConfigError(f"crease_deg must be in (0, 180), got {self.crease_deg}")
        if int(self.line_px) != self.line_px or not 1 <= self.line_px <= 16:
            raise ConfigError(f"line_px must be an integer from 1 to 16, got {self.line_px}")
        if not self.line_px <= self.contour_px <= self.line_px + 8:
            raise ConfigError(
                f"contour_px must be from line_px to line_px + 8, got {self.contour_px}"
            )
        if not 0.05 <= self.step_px <= 16:
            raise ConfigError(f"step_px must be in [0.05, 16], got {self.step_px}")
        if not 0.0 <= self.min_feature_px <= 64:
            raise ConfigError(f"min_feature_px must be in [0, 64], got {self.min_feature_px}")


def _clean_mesh(vertices: np.ndarray, faces: np.ndarray, name: str, index: int):
    """A trimesh of one part with merged vertices and without zero-area or repeated faces."""
    # lazy: trimesh is slow to import; only mesh work needs it
    import trimesh

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    what = f"mesh {index}"
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise FurnitureError(name, None, f"{what}: vertices must be (n, 3) and faces (m, 3)")
    if not np.isfinite(v).all():
        raise FurnitureError(name, None, f"{what} has NaN or infinite vertices")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise FurnitureError(name, None, f"{what} has face indices out of range")
    mesh = trimesh.Trimesh(v, f.astype(np.int64), process=False, validate=False)
    mesh.merge_vertices()
    keep = mesh.nondegenerate_faces(height=1e-12 * max(float(np.ptp(v, axis=0).max()), 1e-300))
    keep &= mesh.unique_faces()
    mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()
    return mesh


def _prepare_part(vertices, faces, name: str, index: int, cos_crease: float):
    """One part's cleaned mesh and candidate edges (``None`` without faces).

    Returns ``(vertices, faces, face_normals, edge_vertices, f0, f1, kind, closed)``.
    """
    m = _clean_mesh(vertices, faces, name, index)
    if len(m.faces) == 0:
        return None
    closed = bool(m.is_watertight and m.is_winding_consistent)
    if closed and m.volume < 0:  # inside-out (e.g. a mirroring pose): face outwards
        m.invert()
    fn = np.asarray(m.face_normals, dtype=np.float64)
    edges = np.asarray(m.edges_sorted)
    edge_face = np.asarray(m.edges_face)
    # one int64 key per undirected edge: a 1-D unique is much faster than axis=0
    keys = edges[:, 0].astype(np.int64) * len(m.vertices) + edges[:, 1]
    _, first, counts = np.unique(keys, return_index=True, return_counts=True)
    # manifold edges: exactly two faces; decide crease vs smooth from the normals
    adj = np.asarray(m.face_adjacency, dtype=np.int64).reshape(-1, 2)
    adj_e = np.asarray(m.face_adjacency_edges, dtype=np.int64).reshape(-1, 2)
    cosang = np.einsum("ij,ij->i", fn[adj[:, 0]], fn[adj[:, 1]])
    kind = np.where(cosang < cos_crease, _CREASE, _SMOOTH)
    one = first[counts == 1]
    many = first[counts >= 3]
    ev = np.concatenate([adj_e, edges[one], edges[many]])
    f0 = np.concatenate([adj[:, 0], edge_face[one], edge_face[many]])
    f1 = np.concatenate([adj[:, 1], edge_face[one], edge_face[many]])
    k = np.concatenate([kind, np.full(len(one), _BOUNDARY), np.full(len(many), _NONMANIFOLD)])
    # a list: LineRenderer.posed appends the part's own Embree scene when first needed
    return [
        np.asarray(m.vertices, dtype=np.float64),
        np.asarray(m.faces, dtype=np.int64),
        fn,
        ev,
        f0,
        f1,
        k,
        closed,
    ]


def _posed_arrays(p: list, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (n, 3) float64, face normals (m, 3) float64)`` of prepared part ``p``
    moved by ``t : (4, 4) float64``."""
    m3 = t[:3, :3]
    v = p[0] @ m3.T + t[:3, 3]
    # outward normals map by the inverse transpose (mirroring poses included)
    n = p[2] @ np.linalg.inv(m3)
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    return v, n


def _static_piece(p: list) -> dict:
    """The pose-independent arrays of one prepared part in its own indices, split into
    smooth (``_s``) and feature (``_k``) edges, for :func:`_compose_static`."""
    v, f, _, ev, f0, f1, k, closed = p[:8]
    # the vertex of f0 opposite the edge tells which side of the edge the surface lies on
    tri = f[f0]
    opp = np.where((tri != ev[:, :1]) & (tri != ev[:, 1:]), tri, -1).max(axis=1)
    out = {"n_vertices": len(v), "faces": f, "closed": closed}
    for tag, sel in (("s", np.flatnonzero(k == _SMOOTH)), ("k", np.flatnonzero(k != _SMOOTH))):
        out["edges_" + tag] = ev[sel]
        out["f0_" + tag] = f0[sel]
        out["f1_" + tag] = f1[sel]
        out["kind_" + tag] = k[sel]
        out["opp_" + tag] = opp[sel]
    comp = LineRenderer._components(out["edges_k"])
    # (nodes sorted by set, set starts, set of each edge, number of sets)
    out["components"] = None if comp is None else (*comp, int(comp[1].size))
    return out


def _compose_static(pieces: list) -> dict:
    """:meth:`LineRenderer._static` of parts from their :func:`_static_piece`: edges sorted
    by kind for cheap per-view masks, every part's smooth edges first, then every part's
    feature edges, each in part order (the order a stable sort of the concatenated
    parts by kind gives). Parts share no vertex, so a feature-edge set never spans two
    parts: the sets are the parts' own."""
    v_off, f_off = [], []
    nv = nf = 0
    for q in pieces:
        v_off.append(nv)
        f_off.append(nf)
        nv += q["n_vertices"]
        nf += len(q["faces"])
    if nf == 0:
        return {"n_faces": 0}
    parts = list(zip(pieces, v_off, f_off, strict=True))

    def cat(name: str, off: str = "") -> np.ndarray:
        # each part's array, shifted into the scene's vertex ("v") or face ("f") indices
        return np.concatenate(
            [q[name] + (vo if off == "v" else fo) if off else q[name] for q, vo, fo in parts]
        )

    def both(name: str, off: str = "") -> np.ndarray:
        return np.concatenate([cat(name + "_s", off), cat(name + "_k", off)])

    opp = np.concatenate(
        [np.where(q["opp_" + t] >= 0, q["opp_" + t] + vo, -1)
         for t in ("s", "k") for q, vo, _ in parts]
    )
    nodes, starts, sets = [], [], []
    node_off = set_off = 0
    for q, vo, _ in parts:
        c = q["components"]
        if c is None:
            continue
        nodes.append(c[0] + vo)
        starts.append(c[1] + node_off)
        sets.append(c[2] + set_off)
        node_off += len(c[0])
        set_off += c[3]
    n_smooth = sum(len(q["edges_s"]) for q in pieces)
    return {
        "n_faces": nf,
        "faces": cat("faces", "v"),
        "n_smooth": n_smooth,
        "edges": both("edges", "v"),
        "f0": both("f0", "f"),
        "f1": both("f1", "f"),
        "kind": both("kind"),
        # an open (or inconsistently wound) part can show its back faces: never cull its
        # creases by facing
        "open": np.concatenate(
            [np.full(len(q["edges_" + t]), not q["closed"]) for t in ("s", "k") for q in pieces]
        ),
        "opp": opp,
        "components": (np.concatenate(nodes), np.concatenate(starts), np.concatenate(sets))
        if nodes else None,
    }


#: Bytes of posed parts (vertices and normals) kept per :class:`_Prepared`.
POSED_BYTES = 128 << 20
#: Bytes of world-frame part scenes kept per :class:`_Prepared` (``world_parts``), at an
#: estimated :data:`SCENE_BYTES_PER_FACE` each triangle (vertices, indices and BVH).
WORLD_SCENES_BYTES = 96 << 20
SCENE_BYTES_PER_FACE = 160


class _WorldScene:
    """An Embree scene of one posed part, with its estimated size for :class:`LRUCache`."""

    __slots__ = ("scene", "nbytes")

    def __init__(self, scene, n_faces: int):
        self.scene, self.nbytes = scene, n_faces * SCENE_BYTES_PER_FACE


def _any_occludes(queries, n: int, dists, query) -> np.ndarray:
    """``run``'s answer of several Embree scenes together: ``0`` where any of them hits
    the ray, ``-1`` elsewhere. ``queries``: ``(scene, origins, dirs)`` per scene, ``n``
    rays each."""
    occluded = np.zeros(n, dtype=bool)
    for scene, origins, dirs in queries:
        occluded |= np.asarray(scene.run(origins, dirs, dists=dists, query=query)) >= 0
    return np.where(occluded, 0, -1)


class _UnionScene:
    """Occlusion by several Embree scenes in one frame (``run`` as Embree's): a ray is
    occluded when any of them occludes it."""

    def __init__(self, scenes: list):
        self.scenes = scenes

    def run(self, origins, dirs, dists, query):
        return _any_occludes(((s, origins, dirs) for s in self.scenes), len(origins), dists,
                             query)


class _Prepared(list):
    """Prepared parts (:meth:`LineRenderer.prepare`) with the static arrays of each set
    of parts drawn so far, and the recently posed parts, up to :data:`POSED_BYTES` (many
    states place the same parts, most of them at the same poses)."""

    def __init__(self, items):
        super().__init__(items)
        self.static: dict[tuple, dict] = {}
        self.posed = LRUCache(POSED_BYTES)
        self.world = LRUCache(WORLD_SCENES_BYTES)
        self._pieces: dict[int, dict] = {}

    def static_for(self, key: tuple) -> dict:
        """:meth:`LineRenderer._static` of the parts ``key`` (sorted part indices, none of
        them ``None``), each part's :func:`_static_piece` computed once: incomplete
        states meet a new set of parts in almost every state, and only the putting
        together is new."""
        if key not in self.static:
            for i in key:
                if i not in self._pieces:
                    self._pieces[i] = _static_piece(self[i])
            self.static[key] = _compose_static([self._pieces[i] for i in key])
        return self.static[key]

    def part(self, i: int, t: np.ndarray) -> tuple:
        """``(vertices, normals)`` of prepared part ``i`` moved by ``t`` (the arithmetic of
        :meth:`LineRenderer.posed`, done once per part and pose: memoized by the exact bytes
        of ``t``, so a cached entry is the same floats)."""
        return self._posed(i, t)[:2]

    def world_scene(self, i: int, t: np.ndarray):
        """An Embree scene of prepared part ``i`` moved by ``t``, in the world frame (the
        triangles of :meth:`part`), built once per part and pose while cached."""
        key = (i, t.tobytes())
        hit = self.world.get(key)
        if hit is None:
            v, _ = self.part(i, t)
            faces = self[i][1]
            hit = _WorldScene(LineRenderer._embree(v[faces]), len(faces))
            self.world.put(key, hit)
        return hit.scene

    def part_box(self, i: int, t: np.ndarray) -> tuple:
        """``(lo, hi)``, ``(3,) float64`` each: the box of :meth:`part`'s vertices."""
        return self._posed(i, t)[2:]

    def _posed(self, i: int, t: np.ndarray) -> tuple:
        key = (i, t.tobytes())
        hit = self.posed.get(key)
        if hit is None:
            v, n = _posed_arrays(self[i], t)
            hit = (v, n, v.min(axis=0), v.max(axis=0))
            self.posed.put(key, hit)
        return hit


class _PartsScene:
    """Occlusion by several part scenes, each in its own frame (``run`` as Embree's).

    The rays are moved into every part's frame by one matrix product (the parts'
    inverse rotations side by side), not one per part: each part's columns are the
    product with its own rotation.
    """

    def __init__(self, scenes: list):
        self.scenes = [s for s, _ in scenes]  # EmbreeScene in the part's frame
        inv = [t for _, t in scenes]  # inverse of the part's transform
        self._rot = np.concatenate([t[:3, :3].T for t in inv], axis=1)  # (3, 3k)
        self._shift = np.concatenate([t[:3, 3] for t in inv])  # (3k,)

    def run(self, origins, dirs, dists, query):
        # the ray o + t d maps to o' + t d' in a part's frame: t, and so tfar, is unchanged
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(dirs, dtype=np.float64)
        n, k = len(o), len(self.scenes)

        def per_part(x: np.ndarray) -> np.ndarray:  # (n, 3k) -> (k, n, 3) float32, C order
            return np.ascontiguousarray(x.reshape(n, k, 3).transpose(1, 0, 2), dtype=np.float32)

        lo_all = per_part(o @ self._rot + self._shift)
        ld_all = per_part(d @ self._rot)
        t_all = np.ascontiguousarray(dists, dtype=np.float32)
        # every part sees every ray: a ray another part occludes costs Embree less than
        # taking it out of the arrays would
        return _any_occludes(zip(self.scenes, lo_all, ld_all, strict=True), n, t_all, query)


class LineRenderer:
    """Line drawings of one fixed scene from any camera.

    Build once per scene (furniture state): it holds the parts' feature edges and an
    Embree scene; :meth:`render` then costs a few milliseconds per view.

    Parameters
    ----------
    meshes : sequence of (vertices, faces)
        One entry per part, already in the normalized frame: ``vertices : (n, 3)
        float64``, ``faces : (m, 3) int64``. Open, non-manifold and zero-area
        triangles are accepted (zero-area and repeated faces are dropped).
    name : str
        What the scene is (a furniture or state id), for error messages.
    **style
        Fields of :class:`LineStyle`.

    Raises
    ------
    FurnitureError
        A mesh with NaN/inf vertices, bad shapes or out-of-range face indices.
    ConfigError
        A bad style value.
    """

    def __init__(
        self, meshes: Sequence[tuple[np.ndarray, np.ndarray]], name: str = "scene", **style
    ):
        try:
            self.style = LineStyle(**style)
        except TypeError as exc:
            raise ConfigError(f"unknown style option: {exc}") from None
        self.style.check()
        self.name = name
        cos_crease = math.cos(math.radians(self.style.crease_deg))
        prepared = [_prepare_part(v, f, name, i, cos_crease) for i, (v, f) in enumerate(meshes)]
        self._setup([p for p in prepared if p is not None])

    @classmethod
    def prepare(
        cls, meshes: Sequence[tuple[np.ndarray, np.ndarray]], name: str = "scene", **style
    ) -> list:
        """Per-part edge analysis, done once, for :meth:`posed` scenes of the same parts.

        Returns
        -------
        prepared : list
            One opaque entry per mesh (``None`` for a mesh without faces).
        """
        st = LineStyle(**style)
        st.check()
        cos_crease = math.cos(math.radians(st.crease_deg))
        return _Prepared(
            _prepare_part(v, f, name, i, cos_crease) for i, (v, f) in enumerate(meshes)
        )

    @classmethod
    def posed(
        cls, prepared: Sequence, transforms: Mapping[int, np.ndarray], name: str = "scene",
        merge_faces: int = 0, world_parts: bool = False, **style,
    ) -> LineRenderer:
        """The scene of prepared parts moved by ``transforms`` (part index -> (4, 4) float64).

        Draws what ``LineRenderer([(T @ v, f) for each part])`` draws, without redoing
        each part's mesh cleaning and edge analysis: a state of a furniture costs an
        Embree scene build instead of a full construction.

        ``merge_faces``: a scene of at most this many triangles gets one Embree scene of
        the posed triangles (cheap to build for low-poly parts, one query per ray batch);
        a larger one, or any with 0, queries each part's scene in its own frame (built
        once per part, shared by every state). The two agree up to float32 rounding of
        grazing rays, so a dataset version fixes the value.

        ``world_parts`` (with memoized ``prepared``): a scene of at most ``merge_faces``
        triangles is queried as one Embree scene per part in the world frame instead,
        each built once per part and pose (:meth:`_Prepared.world_scene`): states share
        most parts at the same poses, and building a scene costs more than the extra
        queries. The same triangles in other scenes: again equal up to float32 rounding
        of grazing rays, so a version fixes it too.
        """
        self = cls.__new__(cls)
        try:
            self.style = LineStyle(**style)
        except TypeError as exc:
            raise ConfigError(f"unknown style option: {exc}") from None
        self.style.check()
        self.name = name
        # a plain list of prepared parts (no memos) is accepted too
        memo = isinstance(prepared, _Prepared)
        # (index, prepared part, transform) of each placed part that has faces
        placed = [(int(i), prepared[int(i)], np.asarray(transforms[i], dtype=np.float64))
                  for i in sorted(transforms) if prepared[int(i)] is not None]
        parts = []
        for i, p, t in placed:
            v, n = prepared.part(i, t) if memo else _posed_arrays(p, t)
            parts.append((v, p[1], n, *p[3:8]))
        st = prepared.static_for(tuple(i for i, _, _ in placed)) if memo else None
        n_faces = (st or {}).get("n_faces", sum(len(p[1]) for p in parts))
        merged = 0 < n_faces <= merge_faces
        box = None
        if memo and placed:
            # the scene's box from the parts' (cached) boxes: the same floats as the
            # vertices' own min and max
            boxes = [prepared.part_box(i, t) for i, _, t in placed]
            box = (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))
        union = merged and world_parts and memo
        self._setup(parts, scene=merged and not union, static=st, box=box)
        if self.n_faces and union:
            self._scene = _UnionScene([prepared.world_scene(i, t) for i, _, t in placed])
        elif self.n_faces and not merged:
            # one Embree scene per part in its own frame, built once per part and shared by
            # every state: a ray is occluded when any placed part occludes it. Building a
            # scene costs ~1.7 us per triangle, more than the extra queries.
            self._part_scenes = []
            for _, p, t in placed:
                if len(p) == 8:
                    p.append(self._embree(p[0][p[1]]))
                self._part_scenes.append((p[8], np.linalg.inv(t)))
            self._scene = _PartsScene(self._part_scenes)
        return self

    def _setup(
        self, parts: list, scene: bool = True, static: dict | None = None, box: tuple | None = None
    ) -> None:
        """Scene arrays from prepared parts (already in the scene's frame).

        ``static``: the pose-independent arrays of the same parts (:meth:`_static`),
        when known: a posed state then only transforms vertices and normals. ``box``:
        the vertices' ``(lo, hi)`` when known.
        """
        if static is None:
            static = self._static(parts)
        self.n_faces = static["n_faces"]
        if self.n_faces == 0:
            self.vertices = np.zeros((0, 3))
            self.faces = np.zeros((0, 3), dtype=np.int64)
            self._scene = None
            self._edges = np.zeros((0, 2), dtype=np.int64)
            return
        self.vertices = np.concatenate([p[0] for p in parts])
        self.faces = static["faces"]
        self._normals = np.concatenate([p[2] for p in parts])
        self._offset = np.einsum("ij,ij->i", self._normals, self.vertices[self.faces[:, 0]])
        self._n_smooth = static["n_smooth"]
        self._edges = static["edges"]
        self._f0 = static["f0"]
        self._f1 = static["f1"]
        self._kind = static["kind"]
        self._open = static["open"]
        # edge end points are gathered per view, for the candidate edges only: a posed
        # state is drawn once or a few times, and most of its edges are smooth
        self._opp = static["opp"]
        self._feature_size = self._component_sizes(static["components"])
        self._scene = self._embree(self.vertices[self.faces]) if scene else None
        if box is not None:
            extent = float((box[1] - box[0]).max())
        else:
            extent = float(np.ptp(self.vertices, axis=0).max()) if len(self.vertices) else 1.0
        self._extent = max(extent, 1e-300)

    @staticmethod
    def _static(parts: list) -> dict:
        """The pose-independent arrays of a scene of prepared parts: faces, candidate
        edges sorted by kind, opposite vertices and feature-edge components (each
        part's :func:`_static_piece`, put together by :func:`_compose_static`)."""
        return _compose_static([_static_piece(p) for p in parts])

    @staticmethod
    def _components(edges: np.ndarray) -> tuple | None:
        """Connected sets of feature edges: ``(nodes sorted by set, set starts, set of
        each edge)``, for :meth:`_component_sizes`."""

        if len(edges) == 0:
            return None
        nodes, inv = np.unique(edges, return_inverse=True)
        inv = inv.reshape(-1, 2)
        g = coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(nodes),) * 2)
        _, label = connected_components(g, directed=False)
        by_set = np.argsort(label, kind="stable")
        starts = np.flatnonzero(np.r_[True, np.diff(label[by_set]) != 0])
        return nodes[by_set], starts, label[inv[:, 0]]

    def _component_sizes(self, components: tuple | None) -> np.ndarray:
        """``(n feature edges,) float64``: bounding-box diagonal of each edge's connected set."""
        if components is None:
            return np.zeros(0)
        nodes, starts, edge_set = components
        p = self.vertices[nodes]
        lo = np.minimum.reduceat(p, starts, axis=0)
        hi = np.maximum.reduceat(p, starts, axis=0)
        diag = np.linalg.norm(hi - lo, axis=1)
        return diag[edge_set]

    @staticmethod
    def _embree(triangles: np.ndarray):

        global _DEVICE
        if _DEVICE is None:
            _DEVICE = rtcore.EmbreeDevice()
        # one Embree device per process: a scene of its own device costs ~0.4 ms more
        scene = rtcore_scene.EmbreeScene(_DEVICE, robust=True)
        mesh_construction.TriangleMesh(scene, np.ascontiguousarray(triangles, dtype=np.float32))
        return scene

    @classmethod
    def from_furniture(
        cls, furniture, poses: Mapping[int, np.ndarray] | None = None, **style
    ) -> LineRenderer:
        """The scene of a furniture state: see :func:`furniture_meshes`."""
        return cls(furniture_meshes(furniture, poses), name=furniture.id, **style)

    # ------------------------------------------------------------------ views
    def _occluded(self, origins: np.ndarray, dirs: np.ndarray, tfar: np.ndarray) -> np.ndarray:
        """``(n,) bool``: whether each ray segment hits a triangle before ``tfar``."""
        if len(origins) == 0:
            return np.zeros(0, dtype=bool)
        hit = self._scene.run(
            np.ascontiguousarray(origins, dtype=np.float32),
            np.ascontiguousarray(dirs, dtype=np.float32),
            dists=np.ascontiguousarray(tfar, dtype=np.float32),
            query="OCCLUDED",
        )
        return np.asarray(hit) >= 0

    def _visible(self, eye: np.ndarray, points: np.ndarray) -> np.ndarray:
        """``(n,) bool``: whether each surface point is seen from ``eye``."""
        d = points - eye
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        d /= dist[:, None]
        # the point's own faces are hit at exactly ``dist``; stop just before them
        eps = 2e-4 * dist + 1e-6 * self._extent
        return ~self._occluded(np.broadcast_to(eye, d.shape), d, dist - eps)

    def render(self, camera: Camera) -> np.ndarray:
        """The line drawing from one camera.

        Returns
        -------
        image : (camera.size, camera.size) uint8
            255 background, 0 ink, antialiased.
        """
        size = int(camera.size)
        img = np.full((size, size), 255, dtype=np.uint8)
        if self._scene is None:
            return img
        st = self.style
        eye = np.asarray(camera.eye, dtype=np.float64)

        front = self._normals @ eye - self._offset > 0.0
        f0, f1 = front[self._f0], front[self._f1]
        sil = f0 != f1
        ns = self._n_smooth
        kind = self._kind
        cand = np.empty(len(kind), dtype=bool)
        cand[:ns] = sil[:ns]
        rest = slice(ns, None)
        # creases of closed parts between two back faces are hidden by the part itself
        cand[rest] = (kind[rest] != _CREASE) | f0[rest] | f1[rest] | self._open[rest]
        # specks: feature sets smaller than min_feature_px at the furniture's centre
        px = float(np.linalg.norm(eye)) / camera.focal
        cand[rest] &= self._feature_size >= st.min_feature_px * px
        idx = np.flatnonzero(cand)
        if len(idx) == 0:
            return img
        a3, b3 = self.vertices[self._edges[idx, 0]], self.vertices[self._edges[idx, 1]]
        # outer-contour candidates: silhouettes and open boundaries (the surface lies on
        # one known side), and on open parts any feature edge (either side may be empty)
        sided = sil[idx] | (kind[idx] == _BOUNDARY)
        probe = sided | (kind[idx] == _NONMANIFOLD) | ((kind[idx] == _CREASE) & self._open[idx])

        pa, za = camera.project(a3)
        pb, zb = camera.project(b3)
        front_ok = (za > 1e-9) & (zb > 1e-9)
        if not front_ok.all():  # behind the eye: not drawable by a pinhole camera
            keep = np.flatnonzero(front_ok)
            idx, a3, b3, pa, pb = idx[keep], a3[keep], b3[keep], pa[keep], pb[keep]
            probe, sided = probe[keep], sided[keep]
        seg = pb - pa
        length = np.sqrt(np.einsum("ij,ij->i", seg, seg))
        n = np.maximum(np.ceil(length / st.step_px).astype(np.int64), 1) + 1
        n_tot = int(n.sum())
        start = np.cumsum(n) - n
        edge = np.repeat(np.arange(len(n)), n)
        local = np.arange(n_tot) - start[edge]
        t = local / (n[edge] - 1)
        d3 = b3 - a3
        pts = a3[edge] + t[:, None] * d3[edge]
        vis = self._visible(eye, pts)

        # class per sample: 0 hidden, 1 inner line, 2 / 3 outer contour with the
        # background on the +normal / -normal side of the edge
        cls = vis.astype(np.int8)
        dirn = seg / np.maximum(length, 1e-12)[:, None]
        nrm = np.column_stack([-dirn[:, 1], dirn[:, 0]])
        pe = probe[edge] & vis
        if pe.any():
            # sided edges: make the normal point away from the surface
            sd = np.flatnonzero(sided)
            pc, _ = camera.project(self.vertices[self._opp[idx[sd]]])
            flip = np.einsum("ij,ij->i", pc - pa[sd], nrm[sd]) > 0
            nrm[sd[flip]] *= -1.0
            sel = np.flatnonzero(pe)
            two = ~sided[edge[sel]]
            sel = np.concatenate([sel, sel[two]])
            sign = np.ones(len(sel))
            sign[len(sel) - int(two.sum()) :] = -1.0
            e = edge[sel]
            reach = (st.contour_px + 0.5) * sign
            uv = pa[e] + t[sel, None] * seg[e] + reach[:, None] * nrm[e]
            o, dr = camera.rays(uv)
            empty = ~self._occluded(o, dr, np.full(len(o), np.inf))
            # a two-sided probe with surface on neither side is no contour either
            n_one = len(sel) - int(two.sum())
            both = np.zeros(len(sel), dtype=bool)
            both[np.flatnonzero(two)] = empty[np.flatnonzero(two)] & empty[n_one:]
            both[n_one:] = both[np.flatnonzero(two)]
            outer = empty & ~both
            cls[sel[outer]] = np.where(sign[outer] > 0, 2, 3)

        # runs of equal nonzero class along each edge
        last = local == n[edge] - 1
        first = local == 0
        new_run = first | np.concatenate([[True], cls[1:] != cls[:-1]])
        end_run = last | np.concatenate([cls[1:] != cls[:-1], [True]])
        rs = np.flatnonzero(new_run & (cls > 0))
        re = np.flatnonzero(end_run & (cls > 0))
        if len(rs) == 0:
            return img
        ts, te = t[rs].copy(), t[re].copy()
        # a neighbour of the other visible class: meet it half way
        prev_vis = ~first[rs]
        prev_vis[prev_vis] = cls[rs[prev_vis] - 1] > 0
        ts[prev_vis] = 0.5 * (t[rs[prev_vis] - 1] + t[rs[prev_vis]])
        next_vis = ~last[re]
        next_vis[next_vis] = cls[re[next_vis] + 1] > 0
        te[next_vis] = 0.5 * (t[re[next_vis]] + t[re[next_vis] + 1])
        # a hidden neighbour: bisect the visibility transition
        bs = np.flatnonzero(~first[rs] & ~prev_vis)
        be = np.flatnonzero(~last[re] & ~next_vis)
        if len(bs) or len(be):
            run_edge = edge[rs]
            e_b = np.concatenate([run_edge[bs], run_edge[be]])
            lo = np.concatenate([t[rs[bs] - 1], t[re[be] + 1]])  # hidden side
            hi = np.concatenate([ts[bs], te[be]])  # visible side
            for _ in range(3):
                mid = 0.5 * (lo + hi)
                ok = self._visible(eye, a3[e_b] + mid[:, None] * d3[e_b])
                hi = np.where(ok, mid, hi)
                lo = np.where(ok, lo, mid)
            ts[bs] = hi[: len(bs)]
            te[be] = hi[len(bs) :]

        run_edge = edge[rs]
        # project the 3D end points: t is linear along the 3D edge, not on screen
        ends, _ = camera.project(
            np.concatenate(
                [
                    a3[run_edge] + ts[:, None] * d3[run_edge],
                    a3[run_edge] + te[:, None] * d3[run_edge],
                ]
            )
        )
        p0, p1 = ends[: len(rs)], ends[len(rs) :]
        outer = cls[rs] >= 2
        seg_xy = [np.stack([p0, p1], axis=1)]
        # the heavier outer contour: the same stroke again, shifted outwards, so the
        # inside of thin parts stays white and joints make no blobs
        extra = st.contour_px - st.line_px
        if extra > 0 and outer.any():
            side = np.where(cls[rs[outer]] == 2, extra, -extra)
            off = (side[:, None] * nrm[run_edge[outer]])[:, None, :]
            seg_xy.append(np.stack([p0[outer], p1[outer]], axis=1) + off)
        # cv2 puts pixel centres at integer coordinates, the camera at i + 0.5
        xy = np.concatenate(seg_xy) - 0.5
        xy = np.clip(np.rint(xy * (1 << _SHIFT)), -(1 << 24), 1 << 24).astype(np.int32)
        if len(xy):
            cv2.polylines(img, xy, False, 0, int(st.line_px), cv2.LINE_AA, _SHIFT)
        return img


# ---------------------------------------------------------------- furniture
def furniture_meshes(
    furniture, poses: Mapping[int, np.ndarray] | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Part meshes of a furniture state in the complete furniture's normalized frame.

    Parameters
    ----------
    furniture : Furniture
    poses : dict of int -> (4, 4) float64, optional
        Part index -> pose in the assembled frame; only these parts are returned.
        Default: every part at its target pose.

    Returns
    -------
    meshes : list of (vertices (n, 3) float64, faces (m, 3) int64), ascending part index

    Raises
    ------
    FurnitureError
        Unknown part index, a bad pose, or a furniture without extent.
    """
    lo, hi = furniture.bounds
    if not (np.isfinite(lo).all() and np.isfinite(hi).all() and float((hi - lo).max()) > 0.0):
        raise FurnitureError(furniture.id, furniture.source or None, "has no extent to draw")
    norm = furniture.normalization
    if poses is None:
        poses = {p.index: p.target for p in furniture.parts}
    out = []
    for i in sorted(poses):
        if not 0 <= int(i) < furniture.n_parts:
            raise FurnitureError(furniture.id, None, f"pose given for unknown part index {i}")
        p = np.asarray(poses[i], dtype=np.float64)
        if p.shape != (4, 4) or not np.isfinite(p).all():
            raise FurnitureError(
                furniture.id, None, f"pose of part {furniture.parts[i].name!r} is not a finite 4x4"
            )
        part = furniture.parts[int(i)]
        out.append((geometry.transform_points(norm @ p, part.vertices), part.faces))
    return out


def render_furniture(
    furniture,
    azimuth: float,
    poses: Mapping[int, np.ndarray] | None = None,
    size: int = SIZE,
    **style,
) -> np.ndarray:
    """One view of a furniture state.

    Parameters
    ----------
    furniture : Furniture
    azimuth : float
        Degrees from +x towards +y (the camera protocol of :mod:`builder.camera`).
    poses : dict of int -> (4, 4) float64, optional
        Part index -> pose in the assembled frame; only these parts are drawn.
        Default: every part at its target (the complete furniture).
    size : int
        Image side, pixels.
    **style
        Fields of :class:`LineStyle`.

    Returns
    -------
    image : (size, size) uint8
    """
    check_size(size)
    return LineRenderer.from_furniture(furniture, poses, **style).render(
        Camera(float(azimuth), size=int(size))
    )


def check_size(size) -> None:
    if int(size) != size or not 16 <= size <= 8192:
        raise ConfigError(f"image size must be an integer from 16 to 8192 pixels, got {size}")


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a ``(h, w) uint8`` image; the same image always gives the same bytes."""
    img = np.ascontiguousarray(image)
    if img.dtype != np.uint8 or img.ndim != 2:
        raise ConfigError(f"expected a (h, w) uint8 image, got {img.dtype} {img.shape}")
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise ConfigError("PNG encoding failed")
    return buf.tobytes()


def write_png(path, image: np.ndarray) -> None:
    """Write :func:`encode_png` bytes atomically, with a plain ``open()``'s mode (0666 - umask)."""

    atomic_write_bytes(path, encode_png(image))


def contact_sheet(
    rows: Sequence[Sequence[tuple[np.ndarray, str]]], title: str = "", label_px: int = 18
) -> np.ndarray:
    """Tiles with a label under each, rows top to bottom, and a title line on top.

    Parameters
    ----------
    rows : sequence of rows, each a sequence of (image (s, s) uint8, label)
        Every tile has the same size.
    title : str
    label_px : int
        Height of the label strip under each tile.

    Returns
    -------
    sheet : (h, w) uint8
    """
    rows = [list(r) for r in rows if len(r)]
    if not rows:
        raise ConfigError("contact sheet needs at least one image")
    s = rows[0][0][0].shape[0]
    cols = max(len(r) for r in rows)
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
    top = label_px + 6 if title else 0
    sheet = np.full((top + len(rows) * (s + label_px), cols * s), 255, dtype=np.uint8)
    if title:
        cv2.putText(sheet, title, (6, label_px), font, 0.5, 0, 1, cv2.LINE_AA)
    for ri, row in enumerate(rows):
        y = top + ri * (s + label_px)
        for ci, (img, label) in enumerate(row):
            if img.shape != (s, s):
                raise ConfigError(f"contact sheet tiles must all be {s}x{s}, got {img.shape}")
            x = ci * s
            sheet[y : y + s, x : x + s] = img
            # a light frame so the tiles read as separate pictures
            cv2.rectangle(sheet, (x, y), (x + s - 1, y + s + label_px - 1), 200, 1)
            cv2.putText(
                sheet, label[:48], (x + 4, y + s + label_px - 5), font, scale, 0, 1, cv2.LINE_AA
            )
    return sheet
