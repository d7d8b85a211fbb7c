"""Mesh kernel of the generator: closed, outward-oriented triangle meshes and the poses
that place them.

A :data:`Mesh` is ``(vertices, faces)``: ``vertices : (n, 3) float64``,
``faces : (m, 3) int64``. Meshes are lofted through rings of convex polygons
(:func:`_loft`: boxes, tapered and raked legs, turned columns), merged into one
manifold (:func:`_union`), moved and mirrored. :func:`_bar` turns an axis-aligned
world box into a part (local mesh plus assembled pose).

The underscore names are private to :mod:`builder.procedural` and shared by its
modules; the package's public API is in :mod:`builder.procedural.api`.
"""

from __future__ import annotations

import math

import numpy as np

from builder import geometry

Mesh = tuple[np.ndarray, np.ndarray]


def _loft(rings) -> Mesh:
    """Closed mesh through ``(k, m, 3)`` rings of planar convex polygons.

    Consecutive rings are joined by quads; the first and last are capped by fans,
    so the result is watertight and consistently oriented (outward normals).
    """
    rings = np.asarray(rings, dtype=np.float64)
    k, m, _ = rings.shape
    v = rings.reshape(-1, 3)
    i = np.arange(k - 1)[:, None]
    j = np.arange(m)[None, :]
    a, b = i * m + j, i * m + (j + 1) % m
    c, d = (i + 1) * m + (j + 1) % m, (i + 1) * m + j
    fan = np.arange(1, m - 1)
    top = (k - 1) * m
    f = np.concatenate(
        [
            np.stack([a, b, c], -1).reshape(-1, 3),
            np.stack([a, c, d], -1).reshape(-1, 3),
            np.stack([np.zeros_like(fan), fan + 1, fan], -1),
            np.stack([np.full_like(fan, top), top + fan, top + fan + 1], -1),
        ]
    ).astype(np.int64)
    tri = v[f]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        f = f[:, ::-1].copy()
    return v, f


def _rect(z, cx, cy, hx, hy) -> list:
    return [
        (cx - hx, cy - hy, z),
        (cx + hx, cy - hy, z),
        (cx + hx, cy + hy, z),
        (cx - hx, cy + hy, z),
    ]


def _rrect(z, cx, cy, hx, hy, rad, n=4) -> list:
    """Rounded rectangle ring (``4 n`` points); ``rad == 0`` gives the plain rectangle."""
    if rad <= 0:
        return _rect(z, cx, cy, hx, hy)
    rad = min(rad, 0.999 * min(hx, hy))
    out = []
    for k, (sx, sy) in enumerate(((1, -1), (1, 1), (-1, 1), (-1, -1))):
        ccx, ccy = cx + sx * (hx - rad), cy + sy * (hy - rad)
        for t in np.linspace(0, 90, n):
            ang = math.radians(-90 + 90 * k + t)
            out.append((ccx + rad * math.cos(ang), ccy + rad * math.sin(ang), z))
    return out


def _ellipse(z, cx, cy, rx, ry=None, n=24, phase=0.0) -> list:
    ry = rx if ry is None else ry
    t = np.radians(phase) + np.linspace(0, 2 * np.pi, n, endpoint=False)
    return [(cx + rx * math.cos(a), cy + ry * math.sin(a), z) for a in t]


def _column(levels) -> Mesh:
    """Loft of horizontal rectangles ``(z, cx, cy, hx, hy)``: boxes, tapered or raked legs."""
    return _loft([_rect(*lv) for lv in levels])


def _round(levels, n=24) -> Mesh:
    """Loft of horizontal circles ``(z, cx, cy, r)``: cylinders, turned legs and columns."""
    return _loft([_ellipse(z, cx, cy, rad, n=n) for z, cx, cy, rad in levels])


def _box(lo, hi) -> Mesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c, h = (lo + hi) / 2, (hi - lo) / 2
    return _column([(lo[2], c[0], c[1], h[0], h[1]), (hi[2], c[0], c[1], h[0], h[1])])


def _union(*meshes: Mesh) -> Mesh:
    """One closed manifold from touching or overlapping closed bodies (manifold3d, float64).

    Composite parts (a side frame, a door with its handle) must be a single
    manifold: concatenated bodies would keep coincident internal faces, which make
    ray-parity inside tests (:meth:`SurfaceQuery.inside`) unreliable.
    """
    # lazy: manifold3d is heavy; only mesh booleans need it
    import manifold3d

    solids = [
        manifold3d.Manifold(
            manifold3d.Mesh64(
                vert_properties=np.ascontiguousarray(v, dtype=np.float64),
                tri_verts=np.ascontiguousarray(f, dtype=np.uint64),
            )
        )
        for v, f in meshes
    ]
    out = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add).to_mesh64()
    v = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    return np.ascontiguousarray(v), np.asarray(out.tri_verts, dtype=np.int64)


def _moved(mesh: Mesh, pose: np.ndarray) -> Mesh:
    return geometry.transform_points(pose, mesh[0]), mesh[1]


def _mirror_x(mesh: Mesh) -> Mesh:
    """Mirror image through the local ``x = 0`` plane (winding flipped to stay outward)."""
    return mesh[0] * np.array([-1.0, 1.0, 1.0]), mesh[1][:, ::-1].copy()


def _translate(x, y, z) -> np.ndarray:
    p = np.eye(4)
    p[:3, 3] = (x, y, z)
    return p


#: Local frame -> world rotation for a bar or board whose local +z runs along world x / y / z.
#: Along x: local x = world z, local y = -world y; along y: local x = world z, local y = world x.
_AXIS_ROT = {
    "x": np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]),
    "y": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
    "z": np.eye(3),
}


def _bar(axis: str, lo, hi) -> tuple[Mesh, np.ndarray]:
    """An axis-aligned world box as a part: local mesh (length or thickness along +z) and pose."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    rot = _AXIS_ROT[axis]
    half = rot.T @ ((hi - lo) / 2)
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = (lo + hi) / 2
    return _box(-np.abs(half), np.abs(half)), pose


def _rx(deg: float) -> np.ndarray:
    a = math.radians(deg)
    p = np.eye(4)
    p[1:3, 1:3] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return p
