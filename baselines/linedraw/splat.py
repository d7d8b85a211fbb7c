"""Surfel splats: a cloud with normals drawn as small oriented disks at a view.

Each point stands for a patch of its surface: a disk of ``radius`` pixels on the
point's tangent plane. Points whose normal faces away from the eye are dropped (on
closed parts a back face is hidden by the part's own front). A pixel of a disk takes
the depth where the pixel's ray meets that tangent plane, not the point's own depth, so
a flat face's depth runs on smoothly from disk to disk and only real steps (one part
in front of another, an edge of a box) show as jumps; the nearest disk wins a pixel.
The result is pixel-aligned with the drawing of the same azimuth
(:class:`builder.camera.Camera`).
"""

from __future__ import annotations

import functools

import numpy as np

from builder.camera import BOUND_RADIUS, DISTANCE, Camera

#: Channels: coverage, depth, camera-frame normal (x right, y down, z forward), and the
#: pixel's distance from its disk's centre over the radius.
CHANNELS = 6
#: Tangent planes seen this obliquely (``|n . ray|`` below it) are clamped, so a disk
#: seen edge-on does not smear depth across its row.
_MIN_FACING = 0.2
#: Depth of a disk pixel stays within this of the point's own (normalized frame units).
_MAX_DEPTH_STEP = 0.05


def nearest_per_pixel(pix: np.ndarray, z: np.ndarray, rad: np.ndarray, x: np.ndarray,
                      y: np.ndarray, n_pixels: int) -> np.ndarray:
    """The winning disk pixel of each covered pixel.

    Parameters
    ----------
    pix : (k,) int64
        Flat pixel index of each disk pixel, in ``[0, n_pixels)``.
    z, rad, x, y : (k,) float64
        Its depth, its distance from its disk's centre, and its point's camera ``x`` and
        ``y``: the order that decides a pixel (nearest, then ties by the rest).

    Returns
    -------
    win : (c,) int64
        Per covered pixel (ascending), the entry first in ``(z, rad, x, y)``: what
        ``np.lexsort((y, x, rad, z, pix))`` would put first, at half its cost (one
        radix sort of the pixel ids and a per-pixel minimum; only exact depth ties,
        as on one plane, are sorted by the rest).
    """
    if not len(pix):
        return np.zeros(0, np.int64)
    o = np.argsort(pix.astype(np.uint16 if n_pixels <= 1 << 16 else np.uint32), kind="stable")
    ps, zs = pix[o], z[o]
    new = np.r_[True, ps[1:] != ps[:-1]]
    starts = np.flatnonzero(new)
    group = np.cumsum(new) - 1
    cand = zs == np.minimum.reduceat(zs, starts)[group]
    ci = np.flatnonzero(cand)
    gi = group[ci]
    win = ci[np.r_[True, gi[1:] != gi[:-1]]]  # each pixel's first nearest entry
    tied = np.flatnonzero(np.add.reduceat(cand.astype(np.int64), starts) > 1)
    if len(tied):
        sel = ci[np.isin(gi, tied)]
        e = o[sel]
        order = np.lexsort((y[e], x[e], rad[e], group[sel]))
        sel = sel[order]
        g = group[sel]
        win[tied] = sel[np.r_[True, g[1:] != g[:-1]]]  # both in ascending pixel order
    return o[win]


@functools.lru_cache(maxsize=64)
def _offsets(radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = int(radius)
    d = np.array([(dx, dy) for dx in range(-r, r + 1) for dy in range(-r, r + 1)
                  if dx * dx + dy * dy <= r * r + 0.5], dtype=np.int64)
    return d[:, 0], d[:, 1], np.hypot(d[:, 0], d[:, 1]) / max(r, 1)


def splat(points: np.ndarray, normals: np.ndarray, azimuth: float, *, size: int = 256,
          radius: int = 3) -> np.ndarray:
    """Surfel images of one cloud at one azimuth.

    Parameters
    ----------
    points, normals : (n, 3) float32
        Normalized furniture frame (the dataset's clouds); unit normals.
    azimuth : float
        Degrees (the view protocol's camera).
    size : int
        Image side in pixels (the protocol's 256).
    radius : int
        Disk radius in pixels.

    Returns
    -------
    images : (6, size, size) float32
        :data:`CHANNELS`; zero where no disk lands. Depth is the camera depth minus
        the camera distance, over the bounding radius. Ties (equal depth, as on one
        plane) go to the disk whose centre is nearest the pixel, then by the point's
        position: the result does not depend on the order of the points.
    """
    cam = Camera(float(azimuth), size=int(size))
    s = cam.size
    cc = cam.to_camera(np.asarray(points, dtype=np.float64))
    nc = np.asarray(normals, dtype=np.float64) @ cam.rotation.T
    front = np.einsum("ij,ij->i", nc, cc) < 0.0
    cc, nc = cc[front], nc[front]
    uv = cam.focal * cc[:, :2] / cc[:, 2:3] + s / 2.0
    u0 = np.floor(uv[:, 0]).astype(np.int64)
    v0 = np.floor(uv[:, 1]).astype(np.int64)
    ox, oy, orad = _offsets(radius)
    m = len(u0)
    u = (u0[None, :] + ox[:, None]).reshape(-1)
    v = (v0[None, :] + oy[:, None]).reshape(-1)
    idx = np.tile(np.arange(m), len(ox))
    rad = np.repeat(orad, m)
    ok = (u >= 0) & (u < s) & (v >= 0) & (v < s)
    u, v, idx, rad = u[ok], v[ok], idx[ok], rad[ok]
    # depth where the pixel centre's ray (x, y, 1) meets the point's tangent plane
    rx = (u + 0.5 - s / 2.0) / cam.focal
    ry = (v + 0.5 - s / 2.0) / cam.focal
    n, p = nc[idx], cc[idx]
    den = n[:, 0] * rx + n[:, 1] * ry + n[:, 2]
    den = np.where(np.abs(den) < _MIN_FACING, np.copysign(_MIN_FACING, den), den)
    z = np.clip(np.einsum("ij,ij->i", n, p) / den, p[:, 2] - _MAX_DEPTH_STEP,
                p[:, 2] + _MAX_DEPTH_STEP)
    pix = v * s + u
    win = nearest_per_pixel(pix, z, rad, p[:, 0], p[:, 1], s * s)
    pix, z, idx, rad = pix[win], z[win], idx[win], rad[win]
    out = np.zeros((CHANNELS, s * s), np.float32)
    out[0, pix] = 1.0
    out[1, pix] = (z - DISTANCE) / BOUND_RADIUS
    out[2:5, pix] = nc[idx].T
    out[5, pix] = rad
    return out.reshape(CHANNELS, s, s)
