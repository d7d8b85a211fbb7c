"""Chair designs: ``4-leg`` and ``side-frame`` (two mirror-image side frames), registered in
that order, and the pieces only chairs use (raked back legs, the back's rails, slats,
cross bars or panel).
"""

from __future__ import annotations

import math

import numpy as np

from builder import geometry
from builder.procedural.build import _FLIP, _Build
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    Mesh,
    _bar,
    _box,
    _column,
    _loft,
    _mirror_x,
    _rect,
    _rrect,
    _rx,
    _translate,
    _union,
)
from builder.procedural.pieces import _INWARD, _leg_mesh
from builder.procedural.registry import design


def _chair_dims(r) -> dict:
    return dict(
        Hs=_u(r, 0.43, 0.48),
        Ws=_u(r, 0.40, 0.48),
        Ds=_u(r, 0.40, 0.47),
        s=_u(r, 0.03, 0.045),
        ts=_u(r, 0.015, 0.035),
        ha=_u(r, 0.05, 0.09),
        ta=_u(r, 0.018, 0.022),
        rake=_pick(r, (0.0, _u(r, 3.0, 12.0)), p=(0.3, 0.7)),
        Hb=_u(r, 0.33, 0.5),
    )


def _back_leg_mesh(x, yb, s, Hs, Hb, rake) -> Mesh:
    """A back leg in world coordinates: vertical to the seat, then raked back ``rake`` degrees."""
    a = math.radians(rake)
    return _column(
        [
            (0.0, x, yb, s / 2, s / 2),
            (Hs, x, yb, s / 2, s / 2),
            (Hs + Hb * math.cos(a), x, yb + Hb * math.sin(a), s / 2, s / 2),
        ]
    )


def _chair_back(b: _Build, r, d: dict, legs: tuple[int, int], leg_role: str, xi: float, yb: float):
    """Back rails, slats, cross bars or panel between the back legs' inner faces (``|x| = xi``),
    in the raked back plane through the legs' centre line ``y = yb``."""
    s, Hs, Hb, rake = d["s"], d["Hs"], d["Hb"], d["rake"]
    back = _translate(0, yb, Hs) @ _rx(-rake)
    bz = back[:3, 2]
    style = _pick(r, ("slat", "splat", "ladder", "cross", "solid"))
    tr = round(min(_u(r, 0.018, 0.03), 0.75 * s), 3)
    top_gap = _pick(r, (0.0, _u(r, 0.01, 0.03)))
    u1 = Hb - top_gap  # top of the top rail, along the back plane
    b.variant["back"] = style

    def rail(role, u0, h, thick):
        mesh, pose = _bar("x", (-xi, -thick / 2, u0), (xi, thick / 2, u0 + h))
        i = b.add(role, mesh, back @ pose)
        for sx, leg in zip((-1, 1), legs, strict=True):
            p = geometry.transform_points(back, np.array([[sx * xi, 0.0, u0 + h / 2]]))[0]
            b.join(i, leg, p, (sx, 0, 0), role, leg_role, _FLIP)
        return i

    if style == "solid":
        hp = _u(r, 0.15, 0.3)
        rail("panel", u1 - hp, hp, round(min(_u(r, 0.012, 0.02), tr), 3))
        return
    hr = _u(r, 0.05, 0.1)
    toprail = rail("rail", u1 - hr, hr, tr)
    if style == "ladder":
        n = _pick(r, (1, 2, 2, 3))
        lo = _u(r, 0.06, 0.12)
        span = u1 - hr - lo
        hl = round(min(_u(r, 0.03, 0.06), 0.6 * span / n), 3)
        for k in range(n):
            rail("rail", lo + span * k / n, hl, tr)
        b.variant["rails"] = n
        return
    hl, ul = _u(r, 0.03, 0.06), _u(r, 0.06, 0.12)
    lower = rail("rail", ul, hl, tr)
    ua, ub = ul + hl, u1 - hr  # between the rails
    if style in ("slat", "splat"):  # splat: one wide central board
        n = _pick(r, (2, 3, 3, 4, 5)) if style == "slat" else 1
        wsl = _u(r, 0.025, 0.07) if style == "slat" else _u(r, 0.1, 0.2)
        wsl = min(wsl, (2 * xi - 0.02 * (n + 1)) / n)
        gap = (2 * xi - n * wsl) / (n + 1)
        tsl = round(min(_u(r, 0.01, 0.02), tr), 3)
        mesh, _ = _bar("z", (-wsl / 2, -tsl / 2, ua), (wsl / 2, tsl / 2, ub))
        for k in range(n):
            xc = -xi + gap + wsl / 2 + k * (wsl + gap)
            i = b.add("slat", mesh, back @ _translate(xc, 0, (ua + ub) / 2))
            for uu, sign, part in ((ua, -1, lower), (ub, 1, toprail)):
                p = geometry.transform_points(back, np.array([[xc, 0, uu]]))[0]
                b.join(i, part, p, sign * bz, "slat", "rail", _FLIP)
        b.variant["slats"] = n
        return
    # cross: two identical bars in front of / behind each other, touching where they cross
    wx, m = _u(r, 0.025, 0.045), _u(r, 0.005, 0.02)
    tx = tr / 2
    h = ub - ua
    x0 = xi - m - wx / 2
    mesh = _loft([_rect(-h / 2, -x0, 0, wx / 2, tx / 2), _rect(h / 2, x0, 0, wx / 2, tx / 2)])
    for sy, rot in ((-1, 0.0), (1, 180.0)):
        pose = back @ _translate(0, sy * tx / 2, (ua + ub) / 2) @ geometry.rot_z(rot)
        i = b.add("crossbar", mesh, pose)
        for uu, sign, part, xx in ((ua, -1, lower, -x0), (ub, 1, toprail, x0)):
            xx = xx if rot == 0 else -xx
            p = geometry.transform_points(back, np.array([[xx, sy * tx / 2, uu]]))[0]
            b.join(i, part, p, sign * bz, "crossbar", "rail", _FLIP)


@design("chair", "4-leg")
def _chair_4leg(b: _Build, r) -> None:
    d = _chair_dims(r)
    Hs, Ws, Ds, s, ts, ha, ta = (d[k] for k in ("Hs", "Ws", "Ds", "s", "ts", "ha", "ta"))
    X, Y = Ws / 2 - s / 2, Ds / 2 - s / 2
    lz = Hs - ts
    style = _pick(r, ("square", "square", "tapered", "round", "turned"))
    stretch = _pick(r, ("none", "h", "box", "sides")) if style == "square" else "none"
    b.variant.update(legs=style, stretchers=stretch)
    e = _u(r, 0.002, s - ta)
    block = ha + _u(r, 0.01, 0.02)
    front_mesh, front_angles = _leg_mesh(style, s, lz, block, r)
    back_legs = []
    for sx in (-1, 1):
        back_legs.append(
            b.add_world("backleg", _back_leg_mesh(sx * X, Y, s, Hs, d["Hb"], d["rake"]))
        )
    if np.abs(b.parts[back_legs[0]].vertices - b.parts[back_legs[1]].vertices).max() < 1e-12:
        b.parts[back_legs[1]].vertices = b.parts[back_legs[0]].vertices
    front = []
    for sx in (-1, 1):
        rot = geometry.rot_z(_INWARD[(sx, -1)] if style == "tapered" else 0.0)
        front.append(b.add("leg", front_mesh, _translate(sx * X, -Y, lz / 2) @ rot))

    def rail(role, axis, lo, hi, pa, pb, a, c, pr_a="leg", pr_c="leg"):
        i = b.add_bar(role, axis, lo, hi)
        dvec = np.eye(3)["xyz".index(axis)]
        b.join(i, a, pa, -dvec, role, pr_a, _FLIP)
        b.join(i, c, pb, dvec, role, pr_c, _FLIP)
        return i

    aprons = []
    for sy, (la, lb) in ((-1, front), (1, back_legs)):
        yc = sy * (Y + s / 2 - e - ta / 2)
        pr = "leg" if sy < 0 else "backleg"
        aprons.append(
            rail(
                "apron",
                "x",
                (-X + s / 2, yc - ta / 2, lz - ha),
                (X - s / 2, yc + ta / 2, lz),
                (-X + s / 2, yc, lz - ha / 2),
                (X - s / 2, yc, lz - ha / 2),
                la,
                lb,
                pr,
                pr,
            )
        )
    for k, sx in enumerate((-1, 1)):
        xc = sx * (X + s / 2 - e - ta / 2)
        aprons.append(
            rail(
                "apron",
                "y",
                (xc - ta / 2, -Y + s / 2, lz - ha),
                (xc + ta / 2, Y - s / 2, lz),
                (xc, -Y + s / 2, lz - ha / 2),
                (xc, Y - s / 2, lz - ha / 2),
                front[k],
                back_legs[k],
                "leg",
                "backleg",
            )
        )
    ov = _u(r, 0.0, 0.02)
    y0, y1 = -Ds / 2 - ov, Ds / 2 - s
    rad = _u(r, 0.0, 0.03)
    seat_mesh = _loft([_rrect(z, 0, 0, Ws / 2 + ov, (y1 - y0) / 2, rad) for z in (-ts / 2, ts / 2)])
    seat = b.add("seat", seat_mesh, _translate(0, (y0 + y1) / 2, Hs - ts / 2))
    for ap in aprons:
        c = b.parts[ap].target[:3, 3]
        b.join(seat, ap, (c[0], c[1], lz), (0, 0, -1), "seat", "apron", _FLIP)
    _chair_back(b, r, d, tuple(back_legs), "backleg", X - s / 2, Y)
    if stretch != "none":
        zs, hs = _u(r, 0.12, 0.2), round(s * _u(r, 0.5, 0.75), 3)
        sides = []
        for k, sx in enumerate((-1, 1)):
            sides.append(
                rail(
                    "stretcher",
                    "y",
                    (sx * X - hs / 2, -Y + s / 2, zs - hs / 2),
                    (sx * X + hs / 2, Y - s / 2, zs + hs / 2),
                    (sx * X, -Y + s / 2, zs),
                    (sx * X, Y - s / 2, zs),
                    front[k],
                    back_legs[k],
                    "leg",
                    "backleg",
                )
            )
        if stretch == "h":
            yc = _u(r, -0.08, 0.04)
            rail(
                "stretcher",
                "x",
                (-X + hs / 2, yc - hs / 2, zs - hs / 2),
                (X - hs / 2, yc + hs / 2, zs + hs / 2),
                (-X + hs / 2, yc, zs),
                (X - hs / 2, yc, zs),
                sides[0],
                sides[1],
                "stretcher",
                "stretcher",
            )
        if stretch == "box":
            for sy, (la, lb) in ((-1, front), (1, back_legs)):
                zz = zs + (hs + 0.01) * (1 if sy < 0 else 0)
                pr = "leg" if sy < 0 else "backleg"
                rail(
                    "stretcher",
                    "x",
                    (-X + s / 2, sy * Y - hs / 2, zz - hs / 2),
                    (X - s / 2, sy * Y + hs / 2, zz + hs / 2),
                    (-X + s / 2, sy * Y, zz),
                    (X - s / 2, sy * Y, zz),
                    la,
                    lb,
                    pr,
                    pr,
                )


@design("chair", "side-frame")
def _chair_sideframe(b: _Build, r) -> None:
    """Two mirror-image side frames (front leg, raked back leg, side rail, inner seat cleat,
    optional arm and stretcher), joined by front/back rails; the seat rests on the cleats."""
    d = _chair_dims(r)
    Hs, Ws, Ds, s, ts, ha, ta = (d[k] for k in ("Hs", "Ws", "Ds", "s", "ts", "ha", "ta"))
    Xo, Y = Ws / 2, Ds / 2 - s / 2
    arms = r.random() < 0.4
    stretch = r.random() < 0.6
    tc, hc = _u(r, 0.015, 0.025), _u(r, 0.02, 0.03)
    b.variant.update(arms=int(arms), stretchers="h" if stretch else "none")
    xl = Xo - s / 2  # leg centre
    za = Hs + _u(r, 0.18, 0.24) if arms else Hs
    rake = math.radians(d["rake"])
    pieces = [
        _column([(0.0, xl, -Y, s / 2, s / 2), (za, xl, -Y, s / 2, s / 2)]),
        _back_leg_mesh(xl, Y, s, Hs, d["Hb"], d["rake"]),
        _box((Xo - s, -Y + s / 2, Hs - ha), (Xo - s + ta, Y - s / 2, Hs)),
        _box((Xo - s - tc, -Y + s / 2, Hs - ts - hc), (Xo - s, Y - s / 2, Hs - ts)),
    ]
    zs, hs = _u(r, 0.12, 0.2), round(s * _u(r, 0.5, 0.75), 3)
    if stretch:
        pieces.append(
            _box((xl - hs / 2, -Y + s / 2, zs - hs / 2), (xl + hs / 2, Y - s / 2, zs + hs / 2))
        )
    if arms:
        wa, hr, ao = _u(r, 0.045, 0.07), _u(r, 0.02, 0.035), _u(r, 0.01, 0.04)
        x0, x1 = Xo - s, Xo - s + wa
        yf = Y - s / 2  # back leg's front face at the seat, moving back with the rake above it
        front_ring = [
            (x0, -Y - s / 2 - ao, za),
            (x1, -Y - s / 2 - ao, za),
            (x1, -Y - s / 2 - ao, za + hr),
            (x0, -Y - s / 2 - ao, za + hr),
        ]
        back_ring = [(x, yf + (z - Hs) * math.tan(rake), z) for x, _, z in front_ring]
        pieces.append(_loft([front_ring, back_ring]))
    right = _union(*pieces)
    c = (right[0].min(0) + right[0].max(0)) / 2
    local = (right[0] - c, right[1])
    left_f = b.add("frame", _mirror_x(local), _translate(-c[0], c[1], c[2]))
    right_f = b.add("frame", local, _translate(*c))
    frames = (left_f, right_f)
    xi = Xo - s
    for sy, role in ((-1, "apron"), (1, "apron")):
        yc = sy * (Y + s / 2 - ta / 2) - sy * (s - ta)  # flush with the legs' inner faces
        i = b.add_bar(role, "x", (-xi, yc - ta / 2, Hs - ha), (xi, yc + ta / 2, Hs))
        for sx, fr in zip((-1, 1), frames, strict=True):
            b.join(i, fr, (sx * xi, yc, Hs - ha / 2), (sx, 0, 0), "apron", "frame", _FLIP)
    seat = b.add(
        "seat",
        _box((-xi, -(Y - s / 2), -ts / 2), (xi, Y - s / 2, ts / 2)),
        _translate(0, 0, Hs - ts / 2),
    )
    for sx, fr in zip((-1, 1), frames, strict=True):
        b.join(seat, fr, (sx * (xi - tc / 2), 0, Hs - ts), (0, 0, -1), "seat", "frame", _FLIP)
    if stretch:
        yc = _u(r, -0.08, 0.04)
        i = b.add_bar(
            "stretcher",
            "x",
            (-xl + hs / 2, yc - hs / 2, zs - hs / 2),
            (xl - hs / 2, yc + hs / 2, zs + hs / 2),
        )
        for sx, fr in zip((-1, 1), frames, strict=True):
            b.join(i, fr, (sx * (xl - hs / 2), yc, zs), (sx, 0, 0), "stretcher", "frame", _FLIP)
    _chair_back(b, r, d, frames, "frame", xi, Y)
