"""Part makers shared by several designs: legs (:func:`_leg_mesh`), top and seat boards
(:func:`_slab`), a top on four legs with aprons, stretchers and a shelf
(:func:`_four_legs`: tables, stools, benches, desks) and a top on two trestle ends
(:func:`_trestle`: tables, benches).

Carcasses, doors and drawers are in :mod:`builder.procedural.carcass`.
"""

from __future__ import annotations

import numpy as np

from builder import geometry
from builder.procedural.build import _FLIP, _SQUARE, _Build
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    Mesh,
    _box,
    _column,
    _ellipse,
    _loft,
    _round,
    _rrect,
    _translate,
    _union,
)


def _leg_mesh(style: str, s: float, length: float, block: float, r) -> tuple[Mesh, tuple | None]:
    """A vertical leg, centred, top at ``+length/2``; returns the mesh and its top site's angles.

    ``block`` is the height of a square top block (the pommel that aprons butt
    against) for round styles; ``tapered`` legs taper on their local +x and +y
    faces below ``block``, so they must be turned to face the furniture's centre.
    """
    h, hs = length / 2, s / 2
    if style == "square":
        return _column([(-h, 0, 0, hs, hs), (h, 0, 0, hs, hs)]), _SQUARE
    if style == "tapered":
        foot = s * _u(r, 0.55, 0.7)
        blk = max(block, 0.08)
        return (
            _column(
                [
                    (-h, -hs + foot / 2, -hs + foot / 2, foot / 2, foot / 2),
                    (h - blk, 0, 0, hs, hs),
                    (h, 0, 0, hs, hs),
                ]
            ),
            _SQUARE,
        )
    top = h - block if block > 0 else h
    rmax = 0.42 * s if block > 0 else hs
    if style == "round":
        body = _round([(-h, 0, 0, rmax), (top, 0, 0, rmax)])
    elif style == "cone":
        body = _round([(-h, 0, 0, rmax * _u(r, 0.55, 0.75)), (top, 0, 0, rmax)])
    else:  # turned: bead under the block, long taper, ring above the foot
        span = top + h
        bead, taper = _u(r, 0.9, 1.0), _u(r, 0.55, 0.7)
        prof = [
            (0.0, 0.8),
            (0.03, bead),
            (0.07, bead),
            (0.11, 0.75),
            (0.8, taper),
            (0.86, taper + 0.15),
            (0.9, taper),
            (1.0, taper - 0.05),
        ]
        body = _round([(top - fz * span, 0, 0, fr * rmax) for fz, fr in reversed(prof)])
    if block > 0:
        return _union(body, _column([(top, 0, 0, hs, hs), (h, 0, 0, hs, hs)])), _SQUARE
    return body, None


#: Rotation about z turning a tapered leg's inner faces (+x, +y) towards the centre,
#: by the signs of the leg's corner.
_INWARD = {(-1, -1): 0.0, (1, -1): 90.0, (1, 1): 180.0, (-1, 1): 270.0}


def _slab(shape: str, hx: float, hy: float, t: float, corner: float, bevel: float) -> Mesh:
    """A centred top or seat board: rectangle (rounded corners), round or oval; optional
    underside bevel."""

    def ring(z, inset):
        if shape == "rect":
            return _rrect(z, 0, 0, hx - inset, hy - inset, max(corner - inset, 0.3 * corner))
        return _ellipse(z, 0, 0, hx - inset, hy - inset, n=48)

    if bevel > 0:
        return _loft([ring(-t / 2, bevel), ring(-t / 2 + 0.5 * t, 0), ring(t / 2, 0)])
    return _loft([ring(-t / 2, 0), ring(t / 2, 0)])


def _four_legs(
    b: _Build,
    r,
    *,
    L,
    W,
    H,
    t,
    s,
    style,
    ox,
    oy,
    apron,
    ha,
    ta,
    stretch,
    zs,
    hs,
    top_role="top",
    shelf=False,
    shape="rect",
    corner=0.0,
    bevel=0.0,
    back_panel=0.0,
) -> dict:
    """Top on four legs with optional aprons, stretchers and a lower shelf.

    ``ox``/``oy``: overhang of the top beyond the legs' outer faces; ``ha``/``ta``:
    apron height/thickness; ``stretch``: ``none`` | ``h`` | ``box`` | ``sides``;
    ``back_panel``: height of a modesty panel replacing the back apron (desks).
    """
    top = b.add(top_role, _slab(shape, L / 2, W / 2, t, corner, bevel), _translate(0, 0, H - t / 2))
    X, Y = L / 2 - ox - s / 2, W / 2 - oy - s / 2  # leg centres
    lz = H - t
    e = _u(r, 0.003, max(0.004, s - ta))  # apron setback from the legs' outer faces
    block = max(ha, back_panel) + _u(r, 0.01, 0.03) if apron else 0.0
    leg_mesh, leg_angles = _leg_mesh(style, s, lz, block, r)
    legs = {}
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        rot = geometry.rot_z(_INWARD[(sx, sy)] if style == "tapered" else 0.0)
        leg = b.add("leg", leg_mesh, _translate(sx * X, sy * Y, lz / 2) @ rot)
        b.join(leg, top, (sx * X, sy * Y, lz), (0, 0, 1), "leg", top_role, leg_angles)
        legs[sx, sy] = leg

    def rail(role, axis, lo, hi, a, bpart, pa, pb):
        i = b.add_bar(role, axis, lo, hi)
        d = np.eye(3)["xyz".index(axis)]
        b.join(i, a, pa, -d, role, "leg", _FLIP)
        b.join(i, bpart, pb, d, role, "leg", _FLIP)
        return i

    out = {"top": top, "legs": legs, "X": X, "Y": Y}
    if apron:
        for sy in (-1, 1):
            yc = sy * (Y + s / 2 - e - ta / 2)
            if sy == 1 and back_panel > 0:
                hp = back_panel
                lo, hi = (-X + s / 2, yc - ta / 2, lz - hp), (X - s / 2, yc + ta / 2, lz)
                rail(
                    "panel",
                    "x",
                    lo,
                    hi,
                    legs[-1, sy],
                    legs[1, sy],
                    (-X + s / 2, yc, lz - hp / 2),
                    (X - s / 2, yc, lz - hp / 2),
                )
                continue
            rail(
                "apron",
                "x",
                (-X + s / 2, yc - ta / 2, lz - ha),
                (X - s / 2, yc + ta / 2, lz),
                legs[-1, sy],
                legs[1, sy],
                (-X + s / 2, yc, lz - ha / 2),
                (X - s / 2, yc, lz - ha / 2),
            )
        for sx in (-1, 1):
            xc = sx * (X + s / 2 - e - ta / 2)
            rail(
                "apron",
                "y",
                (xc - ta / 2, -Y + s / 2, lz - ha),
                (xc + ta / 2, Y - s / 2, lz),
                legs[sx, -1],
                legs[sx, 1],
                (xc, -Y + s / 2, lz - ha / 2),
                (xc, Y - s / 2, lz - ha / 2),
            )
    if stretch != "none":
        sides = []
        if stretch in ("h", "box", "sides"):
            for sx in (-1, 1):
                sides.append(
                    rail(
                        "stretcher",
                        "y",
                        (sx * X - hs / 2, -Y + s / 2, zs - hs / 2),
                        (sx * X + hs / 2, Y - s / 2, zs + hs / 2),
                        legs[sx, -1],
                        legs[sx, 1],
                        (sx * X, -Y + s / 2, zs),
                        (sx * X, Y - s / 2, zs),
                    )
                )
        if stretch == "h":
            h2 = round(hs * 0.9, 3)
            i = b.add_bar(
                "stretcher",
                "x",
                (-X + hs / 2, -h2 / 2, zs - h2 / 2),
                (X - hs / 2, h2 / 2, zs + h2 / 2),
            )
            b.join(i, sides[0], (-X + hs / 2, 0, zs), (-1, 0, 0), "cross", "stretcher", _FLIP)
            b.join(i, sides[1], (X - hs / 2, 0, zs), (1, 0, 0), "cross", "stretcher", _FLIP)
        if stretch in ("box", "long"):
            longs = []
            for sy in (-1, 1):
                longs.append(
                    rail(
                        "stretcher",
                        "x",
                        (-X + s / 2, sy * Y - hs / 2, zs - hs / 2),
                        (X - s / 2, sy * Y + hs / 2, zs + hs / 2),
                        legs[-1, sy],
                        legs[1, sy],
                        (-X + s / 2, sy * Y, zs),
                        (X - s / 2, sy * Y, zs),
                    )
                )
            if shelf:
                tsh = _u(r, 0.012, 0.02)
                z0 = zs + hs / 2
                i = b.add(
                    "shelf",
                    _box((-X + s / 2, -Y - hs / 2, -tsh / 2), (X - s / 2, Y + hs / 2, tsh / 2)),
                    _translate(0, 0, z0 + tsh / 2),
                )
                for k, sy in enumerate((-1, 1)):
                    b.join(i, longs[k], (0, sy * Y, z0), (0, 0, -1), "shelf", "stretcher", _FLIP)
    return out


def _trestle(b: _Build, r, *, L, W, H, t, top_role="top", bench=False) -> None:
    """A top on two identical trestle ends (foot, post(s), bearer) joined by stretchers."""
    top = b.add(
        top_role,
        _slab("rect", L / 2, W / 2, t, _u(r, 0.0, 0.03), _pick(r, (0.0, 0.01))),
        _translate(0, 0, H - t / 2),
    )
    s = 0.6 if bench else 1.0
    Xt = L / 2 - _u(r, 0.12, 0.3) * (0.8 if bench else 1.0)
    tp, wp = _u(r, 0.05, 0.09) * s**0.5, _u(r, 0.08, 0.16) * s**0.5
    twin = not bench and r.random() < 0.35
    lf = W - _u(r, 0.04, 0.16)
    hf, wf = _u(r, 0.06, 0.1) * s**0.5, tp + _u(r, 0.02, 0.05)
    hb = _u(r, 0.05, 0.08) * s**0.5
    lb = lf - _u(r, 0.0, 0.12)
    zt = H - t
    bev = _u(r, 0.01, 0.04)
    if twin:  # two uprights per end, well apart, within the bearer
        wp = _u(r, 0.05, 0.09)
        py = round(max(_u(r, 0.2, 0.32) * lb, wp / 2 + 0.03), 3)
        py = min(py, lb / 2 - wp / 2 - 0.01)
    else:
        py = 0.0

    def beam(y_half, z0, h, w, bevel_down):
        # a bar along y with chamfered ends (on the top for the foot, the bottom for the bearer)
        mesh_rings = []
        for yy, inset in (
            (-y_half, bev),
            (-y_half + 2 * bev, 0.0),
            (y_half - 2 * bev, 0.0),
            (y_half, bev),
        ):
            lo = z0 + (inset if bevel_down else 0.0)
            hi = z0 + h - (0.0 if bevel_down else inset)
            mesh_rings.append(
                [(-w / 2, yy, lo), (w / 2, yy, lo), (w / 2, yy, hi), (-w / 2, yy, hi)]
            )
        return _loft(mesh_rings)

    posts = [
        _box((-tp / 2, yc - wp / 2, hf), (tp / 2, yc + wp / 2, zt - hb))
        for yc in ((-py, py) if twin else (0.0,))
    ]
    end = _union(beam(lf / 2, 0.0, hf, wf, False), *posts, beam(lb / 2, zt - hb, hb, tp, True))
    end = (end[0] - (0.0, 0.0, zt / 2), end[1])
    ends = []
    for sx in (1, -1):
        i = b.add("trestle", end, _translate(sx * Xt, 0, zt / 2) @ geometry.rot_z(90.0 - 90 * sx))
        b.join(i, top, (sx * Xt, 0, zt), (0, 0, 1), "trestle", top_role, _FLIP)
        ends.append(i)
    hs, ts = round(_u(r, 0.07, 0.12) * s**0.5, 3), min(_u(r, 0.03, 0.05), wp)
    # low stretchers clear the feet, high ones the bearers
    z_lo, z_hi = hf + 0.01 + hs / 2, zt - hb - 0.01 - hs / 2
    zc = min(max(_u(r, 0.18, 0.4) * H / 0.75, z_lo), z_hi)
    if twin:
        rows = [(-py, zc), (py, zc)]
    else:
        rows = [(0.0, zc)]
        if not bench and r.random() < 0.4 and z_hi - zc > hs + 0.1:
            rows.append((0.0, z_hi))
    for yc, zc in rows:
        i = b.add_bar(
            "stretcher",
            "x",
            (-Xt + tp / 2, yc - ts / 2, zc - hs / 2),
            (Xt - tp / 2, yc + ts / 2, zc + hs / 2),
        )
        b.join(i, ends[1], (-Xt + tp / 2, yc, zc), (-1, 0, 0), "stretcher", "trestle", _FLIP)
        b.join(i, ends[0], (Xt - tp / 2, yc, zc), (1, 0, 0), "stretcher", "trestle", _FLIP)
    b.variant.update(posts=2 if twin else 1, stretchers=len(rows))
