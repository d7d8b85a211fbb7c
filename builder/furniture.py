"""The one representation of a furniture, shared by every stage.

A :class:`Furniture` holds its :class:`Part` meshes (each in its own frame, with
its target pose in the assembled frame), its connection and landmark
:class:`Site` frames, the weld pairs that may connect, the seed part and the
groups of interchangeable parts, found from geometry.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numpy as np

from builder import geometry, sample
from builder.errors import FurnitureError
from builder.proximity import SurfaceQuery

CONNECTOR = "connector"
LANDMARK = "landmark"

#: Landmark names that count as faces a part can be mis-mounted on or by.
FACE_LANDMARKS = ("top", "bottom")


@dataclass(eq=False)
class Site:
    """A frame on a part: a connector (label pair, allowed angles) or a landmark.

    Attributes
    ----------
    part : int
        Index of the part that carries the site.
    name : str
        Name as in the source (e.g. ``"leg-table,0,90,conn_site1"``).
    kind : str
        ``"connector"`` or ``"landmark"``.
    role, partner : str
        The label pair ``"role-partner"``: this part's role and the role it mates
        with. Landmarks have ``role = partner = ""``.
    frame : (4, 4) float64
        Site frame in the part's own frame; +z is the site's up axis.
    angles : tuple of float, or None
        Allowed rotations (degrees) about the up axis; ``None`` means any rotation.
    index : int
        Connector number (``conn_siteN``), or 0.
    landmark : str
        ``"top"``, ``"bottom"``, ``"corner3"``, ... for landmarks, else ``""``.
    """

    part: int
    name: str
    kind: str
    role: str
    partner: str
    frame: np.ndarray
    angles: tuple[float, ...] | None
    index: int = 0
    landmark: str = ""

    @property
    def label(self) -> str:
        return f"{self.role}-{self.partner}"

    def mates(self, other: Site) -> bool:
        """Whether the labels are complementary (``A-B`` with ``B-A``)."""
        return (
            self.kind == CONNECTOR
            and other.kind == CONNECTOR
            and self.role == other.partner
            and self.partner == other.role
        )


@dataclass(eq=False)
class Part:
    """A rigid part.

    Attributes
    ----------
    index : int
        Position in ``Furniture.parts``.
    name : str
        Name as in the source (e.g. the MuJoCo body name).
    vertices : (n, 3) float64
        Mesh vertices in the part's own frame, metres.
    faces : (m, 3) int64
    target : (4, 4) float64
        Pose of the part frame in the assembled furniture.
    """

    index: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    target: np.ndarray

    @functools.cached_property
    def area(self) -> float:
        return float(sample.face_areas_normals(self.vertices, self.faces)[0].sum())

    @functools.cached_property
    def moments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Surface centroid ``(3,)``, principal moments ``(3,)`` (ascending) and axes ``(3, 3)``.

        Area-weighted second moments of the surface, so they do not depend on
        tessellation or on the mesh being watertight.
        """
        tri = self.vertices[self.faces]
        areas, _ = sample.face_areas_normals(self.vertices, self.faces)
        total = areas.sum()
        centroid = (areas[:, None] * tri.mean(axis=1)).sum(axis=0) / total
        t = tri - centroid
        s = t.sum(axis=1)
        # exact integral of x x^T over each triangle
        second = np.einsum("f,fij->ij", areas / 12.0, np.einsum("fvi,fvj->fij", t, t)) + np.einsum(
            "f,fi,fj->ij", areas / 12.0, s, s
        )
        cov = second / total
        values, axes = np.linalg.eigh(cov)
        if np.linalg.det(axes) < 0:
            axes[:, 2] = -axes[:, 2]
        return centroid, values, axes

    @functools.cached_property
    def extent(self) -> float:
        """Diagonal of the part's bounding box, metres."""
        return float(np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)))

    @functools.cached_property
    def samples(self) -> np.ndarray:
        """``(256, 3) float64`` deterministic surface samples in the part frame."""
        rng = geometry.rng_for("part-samples", self.name, len(self.faces))
        pts, _ = sample.sample_surface(self.vertices, self.faces, 256, rng)
        return pts

    def trimesh(self):
        # lazy: trimesh is slow to import; only mesh work needs it
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


@dataclass(eq=False)
class Furniture:
    """A furniture: parts, sites, weld pairs, seed part, interchangeable groups.

    Attributes
    ----------
    id : str
        e.g. ``"chair_ivar_0668"``.
    family : str
        e.g. ``"ivar"``.
    cls : str
        ``bookcase``, ``chair``, ``table``, ...
    parts : list of Part
    sites : list of Site
    welds : tuple of (int, int)
        Part pairs that may connect, ``i < j``.
    seed : int
        The part assembly starts from; it stays at its target pose.
    source : str
        Where it came from (file path or generator spec).
    license : str
    source_files : dict
        File name -> sha256 of every source file read.
    """

    id: str
    family: str
    cls: str
    parts: list[Part]
    sites: list[Site]
    welds: tuple[tuple[int, int], ...]
    seed: int
    source: str = ""
    license: str = ""
    source_files: dict[str, str] = field(default_factory=dict)

    # ------------------------------------------------------------------ derived
    @property
    def n_parts(self) -> int:
        return len(self.parts)

    def sites_of(self, part: int, kind: str | None = None) -> list[Site]:
        return [s for s in self.sites if s.part == part and (kind is None or s.kind == kind)]

    @functools.cached_property
    def connectors(self) -> list[Site]:
        return [s for s in self.sites if s.kind == CONNECTOR]

    def role_of(self, part: int) -> str:
        """Most common connector role on the part (``""`` if it has none)."""
        roles = [s.role for s in self.sites_of(part, CONNECTOR)]
        return max(sorted(set(roles)), key=roles.count) if roles else ""

    @functools.cached_property
    def extent(self) -> float:
        """Diagonal of the assembled furniture's bounding box, metres."""
        lo, hi = self.bounds
        return float(np.linalg.norm(hi - lo))

    @functools.cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Assembled bounding box, ``(3,)`` min and ``(3,)`` max."""
        pts = np.concatenate([geometry.transform_points(p.target, p.vertices) for p in self.parts])
        return pts.min(axis=0), pts.max(axis=0)

    @functools.cached_property
    def normalization(self) -> np.ndarray:
        """``(4, 4)`` similarity: assembled bbox centre to origin, longest side to 0.5 m.

        Every state of the furniture (and every view) uses this transform of the
        complete furniture, so a lone part stays small and in place.
        """
        lo, hi = self.bounds
        s = 0.5 / float((hi - lo).max())
        out = np.eye(4) * s
        out[3, 3] = 1.0
        out[:3, 3] = -s * (lo + hi) / 2.0
        return out

    @functools.cached_property
    def groups(self) -> list[tuple[int, ...]]:
        """Interchangeable parts: same surface up to a proper rigid motion."""
        return [tuple(g) for g in _find_groups(self)[0]]

    @functools.cached_property
    def group_of(self) -> np.ndarray:
        """``(n_parts,) int64``: index into :attr:`groups` of each part."""
        out = np.zeros(self.n_parts, dtype=np.int64)
        for gi, g in enumerate(self.groups):
            out[list(g)] = gi
        return out

    @functools.cached_property
    def to_rep(self) -> list[np.ndarray]:
        """Per part, ``(4, 4)`` pose taking the part's mesh onto its group representative's.

        The representative is the group's lowest part index; its own entry is identity.
        """
        return _find_groups(self)[1]

    def summary(self) -> dict:
        return {
            "id": self.id,
            "class": self.cls,
            "family": self.family,
            "n_parts": self.n_parts,
            "n_sites": len(self.sites),
            "n_connectors": len(self.connectors),
            "seed": self.parts[self.seed].name,
            "welds": [[self.parts[i].name, self.parts[j].name] for i, j in self.welds],
            "label_pairs": sorted({s.label for s in self.connectors}),
            "interchangeable": [[self.parts[i].name for i in g] for g in self.groups if len(g) > 1],
        }

    # ---------------------------------------------------------------- validation
    def validate(self) -> None:
        """Raise :class:`FurnitureError` on anything a later stage would trip over."""
        if self.n_parts < 2:
            raise FurnitureError(
                self.id, self.source, f"needs at least 2 parts, has {self.n_parts}"
            )
        for p in self.parts:
            if p.vertices.ndim != 2 or p.vertices.shape[1] != 3 or len(p.faces) == 0:
                raise FurnitureError(self.id, self.source, f"part {p.name!r} has no triangles")
            if not np.isfinite(p.vertices).all() or not np.isfinite(p.target).all():
                raise FurnitureError(
                    self.id, self.source, f"part {p.name!r} has NaN or inf geometry"
                )
            if p.faces.min() < 0 or p.faces.max() >= len(p.vertices):
                raise FurnitureError(
                    self.id, self.source, f"part {p.name!r} has faces out of range"
                )
            if not p.area > 1e-12:
                raise FurnitureError(self.id, self.source, f"part {p.name!r} has zero surface area")
        labels = {(s.role, s.partner) for s in self.connectors}
        for s in self.connectors:
            if (s.partner, s.role) not in labels:
                raise FurnitureError(
                    self.id,
                    self.source,
                    f"site {s.name!r} on part {self.parts[s.part].name!r}: "
                    f"label {s.label!r} has no partner site labelled {s.partner}-{s.role!s}",
                )
        for i, j in self.welds:
            if not (0 <= i < self.n_parts and 0 <= j < self.n_parts) or i == j:
                raise FurnitureError(self.id, self.source, f"weld pair ({i}, {j}) is not two parts")
        reach = {self.seed}
        grew = True
        while grew:
            grew = False
            for i, j in self.welds:
                if (i in reach) != (j in reach):
                    reach |= {i, j}
                    grew = True
        if len(reach) != self.n_parts:
            lost = [self.parts[i].name for i in range(self.n_parts) if i not in reach]
            raise FurnitureError(
                self.id, self.source, f"parts {lost} cannot be reached from the seed part via welds"
            )


def choose_seed(parts: list[Part], welds) -> int:
    """The base part: most weld connections, then largest surface area, then lowest index."""
    degree = np.zeros(len(parts))
    for i, j in welds:
        degree[i] += 1
        degree[j] += 1
    return max(range(len(parts)), key=lambda k: (degree[k], round(parts[k].area, 9), -k))


# ---------------------------------------------------------------------- groups
_CUBE_ROTATIONS = [
    np.array(m)
    for m in {
        tuple(map(tuple, np.array(perm_mat) * np.array(signs)[None, :]))
        for perm in itertools.permutations(range(3))
        for signs in itertools.product((1, -1), repeat=3)
        for perm_mat in [np.eye(3)[:, list(perm)]]
        if np.linalg.det(np.eye(3)[:, list(perm)] * np.array(signs)[None, :]) > 0
    }
]
_CUBE_ROTATIONS.sort(key=lambda m: tuple(m.ravel()))


def _same_shape(a: Part, b: Part, deviation: tuple[float, float]) -> bool:
    """Whether an alignment's (p95, max) surface deviation makes two parts the same shape.

    The p95 bound is tight; the max bound is looser because identical parts come
    with different tessellations (Ivar's back rails: 270 vs 402 faces, 5 mm apart on
    their curved edges).
    """
    size = max(a.extent, b.extent)
    return deviation[0] <= max(1e-3, 0.01 * size) and deviation[1] <= max(2e-3, 0.03 * size)


def align_parts(a: Part, b: Part) -> tuple[np.ndarray | None, tuple[float, float]]:
    """Best proper rigid motion taking ``a``'s surface onto ``b``'s.

    Candidates are the 24 proper rotations between the two principal frames (so
    square cross-sections and other symmetric moments are covered), each scored by
    point-to-surface distance in both directions. Mirror images can only match if
    they are also rotations of each other.

    Returns
    -------
    pose : (4, 4) float64 or None
        ``None`` when the shapes differ (areas or moments disagree).
    deviation : (float, float)
        95th percentile and max distance of the surfaces after alignment, metres.
    """

    inf = (float("inf"), float("inf"))
    if abs(a.area - b.area) > 0.05 * max(a.area, b.area):
        return None, inf
    ca, va, ea = a.moments
    cb, vb, eb = b.moments
    if np.abs(np.sqrt(va) - np.sqrt(vb)).max() > 0.05 * np.sqrt(max(va.max(), vb.max())):
        return None, inf
    qb = SurfaceQuery(b.vertices, b.faces)
    qa = SurfaceQuery(a.vertices, a.faces)
    best, best_dev = None, inf
    for g in _CUBE_ROTATIONS:
        rot = eb @ g @ ea.T
        p = np.eye(4)
        p[:3, :3] = rot
        p[:3, 3] = cb - rot @ ca
        d1 = qb.distance(geometry.transform_points(p, a.samples))
        if np.quantile(d1, 0.95) >= best_dev[0]:
            continue
        # both directions, so a part is not matched onto a larger one it lies on
        d2 = qa.distance(geometry.transform_points(geometry.invert(p), b.samples))
        dev = (
            float(max(np.quantile(d1, 0.95), np.quantile(d2, 0.95))),
            float(max(d1.max(), d2.max())),
        )
        if dev[0] < best_dev[0]:
            best, best_dev = p, dev
    return best, best_dev


def _find_groups(f: Furniture) -> tuple[list[list[int]], list[np.ndarray]]:
    cache = f.__dict__.setdefault("_group_cache", None)
    if cache is not None:
        return cache
    groups: list[list[int]] = []
    to_rep = [np.eye(4) for _ in f.parts]
    for p in f.parts:
        for g in groups:
            rep = f.parts[g[0]]
            pose, dev = align_parts(p, rep)
            if pose is not None and _same_shape(p, rep, dev):
                g.append(p.index)
                to_rep[p.index] = pose
                break
        else:
            groups.append([p.index])
    f.__dict__["_group_cache"] = (groups, to_rep)
    return groups, to_rep
