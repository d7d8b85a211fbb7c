"""Carcasses (two sides, top, bottom, back, shelves and a base) with the doors and
drawers hung in them: bookcases, cabinets and the desk's drawer pedestal.
"""

from __future__ import annotations

import numpy as np

from builder.procedural.build import _FLIP, _Build
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    Mesh,
    _bar,
    _box,
    _mirror_x,
    _moved,
    _round,
    _translate,
    _union,
)
from builder.procedural.pieces import _leg_mesh


def _carcass(
    b: _Build,
    r,
    *,
    W,
    H,
    D,
    tp,
    base,
    top_kind,
    back_kind,
    shelves,
    shelf_setback,
    kick=(0.0, 0.0),
    divider=False,
) -> dict:
    """Two sides, top, bottom, back and shelves, on a plinth, legs, toe kick or the floor.

    Sides are boards in the y-z plane; ``back_kind`` ``inset`` puts the back in rabbets
    of the sides; ``base`` ``kick`` notches the sides' front bottom corner (``kick`` =
    depth, height) and recesses a kick board, which with rabbets makes the sides mirror
    images of each other. ``divider`` stands a vertical board between bottom and top in
    the middle, with the shelves in each bay.
    """
    tb = _u(r, 0.003, 0.006) if back_kind != "panel" else tp
    hp = _u(r, 0.05, 0.1) if base == "plinth" else 0.0
    hl = _u(r, 0.08, 0.18) if base == "legs" else 0.0
    kd, hk = kick
    z_side0 = hl + tp if base == "legs" else 0.0
    z_bot = {"plinth": hp, "legs": hl, "kick": hk}.get(base, _u(r, 0.0, 0.04))
    z_side1 = H - tp if top_kind == "overlay" else H
    xi = W / 2 - tp  # sides' inner faces
    rb = tb if back_kind == "inset" else 0.0  # rabbet depth (along y)
    rd = round(tp / 2, 3)  # rabbet width (into the side's thickness)
    y_back = D / 2 - rb  # carcass boards stop here (front of the back panel)

    # right side in world coordinates (x from xi to W/2), mirrored for the left
    boxes = []
    y0 = -D / 2
    if base == "kick":
        boxes.append(_box((xi, y0 + kd, z_side0), (W / 2, y_back, hk)))
        boxes.append(_box((xi, y0, hk), (W / 2, y_back, z_side1)))
    else:
        boxes.append(_box((xi, y0, z_side0), (W / 2, y_back, z_side1)))
    if rb > 0:
        boxes.append(_box((xi + rd, y_back, z_side0), (W / 2, D / 2, z_side1)))
    right = _union(*boxes)
    c = (right[0].min(0) + right[0].max(0)) / 2
    local = (right[0] - c, right[1])
    # the left side is the mirror image: the same board for plain or only rabbeted sides
    # (congruent by a half turn), a true left/right pair when notched and rabbeted
    left = b.add("side", _mirror_x(local), _translate(-c[0], c[1], c[2]))
    right_i = b.add("side", local, _translate(*c))
    sides = (left, right_i)
    zc_side = (z_side0 + z_side1) / 2

    def board(role, z0, depth_front, full=False, overhang=0.0):
        """A horizontal board between (or, ``full``, under/over) the sides."""
        x = W / 2 + overhang if full else xi
        y1 = D / 2 if (full and back_kind != "overlay") else y_back
        if full and role == "top" and back_kind == "overlay":
            y1 = D / 2 + tb
        i = b.add_bar(role, "z", (-x, -D / 2 + depth_front - overhang, z0), (x, y1, z0 + tp))
        return i

    out = {"sides": sides, "xi": xi, "y_back": y_back}
    # bottom
    if base == "legs":
        bot = board("bottom", hl, 0.0, full=True)
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(
                sd,
                bot,
                (sx * (W / 2 - tp / 2), (y0 + y_back) / 2, hl + tp),
                (0, 0, -1),
                "side",
                "bottom",
                _FLIP,
            )
    else:
        bot = board("bottom", z_bot, 0.0)
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(
                bot,
                sd,
                (sx * xi, (y0 + y_back) / 2, z_bot + tp / 2),
                (sx, 0, 0),
                "bottom",
                "side",
                _FLIP,
            )
    out["bottom"] = bot
    # top
    if top_kind == "overlay":
        oh = _u(r, 0.0, 0.02)
        top = board("top", H - tp, 0.0, full=True, overhang=oh)
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(
                top,
                sd,
                (sx * (W / 2 - tp / 2), (y0 + y_back) / 2, H - tp),
                (0, 0, -1),
                "top",
                "side",
                _FLIP,
            )
    else:
        top = board("top", H - tp, 0.0)
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(
                top, sd, (sx * xi, (y0 + y_back) / 2, H - tp / 2), (sx, 0, 0), "top", "side", _FLIP
            )
    out["top"] = top
    z_in0, z_in1 = z_bot + tp, H - tp
    out["z_in"] = (z_in0, z_in1)
    yc = (y0 + y_back) / 2
    # bays between the sides (and a middle divider): (x from, x to, left part, right part)
    if divider:
        div = b.add_bar("divider", "x", (-tp / 2, y0, z_in0), (tp / 2, y_back, z_in1))
        b.join(div, bot, (0, yc, z_in0), (0, 0, -1), "divider", "bottom", _FLIP)
        b.join(div, top, (0, yc, z_in1), (0, 0, 1), "divider", "top", _FLIP)
        bays = [(-xi, -tp / 2, sides[0], div), (tp / 2, xi, div, sides[1])]
    else:
        bays = [(-xi, xi, sides[0], sides[1])]
    # shelves, identical, evenly spaced
    if shelves:
        mesh = None
        gap = (z_in1 - z_in0 - shelves * tp) / (shelves + 1)
        for k in range(shelves):
            z0 = z_in0 + gap * (k + 1) + tp * k
            for xa, xb, pa, pb in bays:
                lo, hi = (xa, -D / 2 + shelf_setback, z0), (xb, y_back, z0 + tp)
                m, pose = _bar("z", lo, hi)
                i = b.add("shelf", mesh or m, pose)
                mesh = b.parts[i].vertices, b.parts[i].faces
                for sx, x, part in ((-1, xa, pa), (1, xb, pb)):
                    role = "side" if part in sides else "divider"
                    p = (x, (lo[1] + hi[1]) / 2, z0 + tp / 2)
                    b.join(i, part, p, (sx, 0, 0), "shelf", role, _FLIP)
    # back
    if back_kind == "overlay":
        zb0 = hl if base == "legs" else z_side0
        i = b.add_bar("back", "y", (-W / 2, D / 2, zb0), (W / 2, D / 2 + tb, z_side1))
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(
                i,
                sd,
                (sx * (W / 2 - tp / 2), D / 2, (zb0 + z_side1) / 2),
                (0, -1, 0),
                "back",
                "side",
                _FLIP,
            )
    elif back_kind == "inset":
        xb = xi + rd
        i = b.add_bar("back", "y", (-xb, y_back, z_side0), (xb, D / 2, z_side1))
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(i, sd, (sx * xb, D / 2 - tb / 2, zc_side), (sx, 0, 0), "back", "side", _FLIP)
    # base
    if base == "plinth":
        sb = _u(r, 0.0, 0.03)
        i = b.add_bar("plinth", "x", (-xi, y0 + sb, 0.0), (xi, y0 + sb + tp, hp))
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(i, sd, (sx * xi, y0 + sb + tp / 2, hp / 2), (sx, 0, 0), "plinth", "side", _FLIP)
    elif base == "kick":
        i = b.add_bar("plinth", "x", (-xi, y0 + kd, 0.0), (xi, y0 + kd + tp, hk))
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(i, sd, (sx * xi, y0 + kd + tp / 2, hk / 2), (sx, 0, 0), "plinth", "side", _FLIP)
    elif base == "legs":
        s = _u(r, 0.03, 0.05)
        style = _pick(r, ("square", "cone"))
        mesh, angles = _leg_mesh(style, s, hl, 0.0, r)
        inset = _u(r, 0.01, 0.04)
        for sx in (-1, 1):
            for sy in (-1, 1):
                x, y = sx * (W / 2 - inset - s / 2), (y0 + D / 2) / 2 + sy * (D / 2 - inset - s / 2)
                i = b.add("leg", mesh, _translate(x, y, hl / 2))
                b.join(i, bot, (x, y, hl), (0, 0, 1), "leg", "bottom", angles)
    b.variant.update(base=base, back=back_kind, shelves=shelves, divider=int(divider))
    return out


def _door(W, Hd, td, hinge: int, handle: str, hz: float, hd: float) -> Mesh:
    """A door in world-aligned coordinates (x across, z up, front at -y), hinged on side
    ``hinge`` (-1 left, +1 right), with its handle near the other edge at height ``hz``."""
    panel = _box((-W / 2, -td, 0.0), (W / 2, 0.0, Hd))
    xh = -hinge * (W / 2 - hd)
    if handle == "knob":
        knob = _round(
            [(0.0, 0, 0, 0.007), (0.018, 0, 0, 0.007), (0.024, 0, 0, 0.013), (0.032, 0, 0, 0.013)],
            n=16,
        )
        # knob axis (local z) along -y out of the door's front face: (x, y, z) -> (x, -z, y)
        to_door = np.array([[1.0, 0, 0, xh], [0, 0, -1.0, -td], [0, 1.0, 0, hz], [0, 0, 0, 1.0]])
        return _union(panel, _moved(knob, to_door))
    ln = 0.12 if handle == "bar" else 0.2
    hz = min(max(hz, ln / 2 + 0.03), Hd - ln / 2 - 0.03)
    posts = [
        _box((xh - 0.006, -td - 0.025, z - 0.006), (xh + 0.006, -td, z + 0.006))
        for z in (hz - ln / 2 + 0.01, hz + ln / 2 - 0.01)
    ]
    grip = _box((xh - 0.006, -td - 0.035, hz - ln / 2), (xh + 0.006, -td - 0.025, hz + ln / 2))
    return _union(panel, *posts, grip)


def _drawers(
    b: _Build, r, *, sides, xi, x_c, y_front, y_back, z0, z1, n, graduated, tf, ow, knobs
) -> None:
    """``n`` drawers stacked between ``z0`` and ``z1``: a box running between the inner faces
    (``x_c +- xi``) of ``sides`` with an overlay front of half-width ``ow`` and knobs."""
    g = 0.003
    weights = np.linspace(1.0, 1.4, n) if graduated else np.ones(n)
    heights = (z1 - z0) * weights / weights.sum()
    zz = z0
    cache: dict[float, Mesh] = {}
    for k in range(n):
        hf = float(heights[n - 1 - k])  # the tallest drawer at the bottom
        key = round(hf, 9)
        if key not in cache:
            body = _box((-xi, 0.0, 0.015), (xi, y_back - y_front - 0.01, hf - 0.02))
            front = _box((-ow, -tf, g / 2), (ow, 0.0, hf - g / 2))
            pieces = [body, front]
            xs = (0.0,) if knobs == 1 else (-ow / 2, ow / 2)
            for xk in xs:
                pieces.append(
                    _box(
                        (xk - 0.03 * (knobs == 1) - 0.008, -tf - 0.022, hf / 2 - 0.008),
                        (xk + 0.03 * (knobs == 1) + 0.008, -tf, hf / 2 + 0.008),
                    )
                )
            m = _union(*pieces)
            c = (m[0].min(0) + m[0].max(0)) / 2
            cache[key] = ((m[0] - c, m[1]), c)
        mesh, c = cache[key]
        i = b.add("drawer", mesh, _translate(x_c + c[0], y_front + c[1], zz + c[2]))
        for sx, sd in zip((-1, 1), sides, strict=True):
            p = (x_c + sx * xi, (y_front + y_back) / 2, zz + hf / 2)
            b.join(i, sd, p, (sx, 0, 0), "drawer", "side", _FLIP)
        zz += hf
