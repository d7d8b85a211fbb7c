"""Desk designs: ``panel`` (side panels and a modesty panel), ``4-leg`` and ``pedestal`` (a
drawer pedestal and a panel leg), registered in that order.
"""

from __future__ import annotations

from builder.procedural.build import _FLIP, _Build
from builder.procedural.carcass import _drawers
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    _translate,
)
from builder.procedural.pieces import _four_legs, _slab
from builder.procedural.registry import design


@design("desk", "panel")
def _desk_panel(b: _Build, r) -> None:
    """A top on two side panels with a modesty panel at the back."""
    W, D, H = _u(r, 1.0, 1.6), _u(r, 0.55, 0.8), _u(r, 0.72, 0.76)
    t, te = _u(r, 0.022, 0.04), _u(r, 0.018, 0.04)
    inset, fd = _u(r, 0.0, 0.06), _u(r, 0.0, 0.05)
    zt = H - t
    top = b.add(
        "top", _slab("rect", W / 2, D / 2, t, _u(r, 0.0, 0.02), 0.0), _translate(0, 0, H - t / 2)
    )
    Xe = W / 2 - inset - te / 2
    De = D - 2 * fd
    sides = []
    for sx in (-1, 1):
        i = b.add_bar(
            "panel", "x", (sx * Xe - te / 2, -De / 2, 0.0), (sx * Xe + te / 2, De / 2, zt)
        )
        b.join(i, top, (sx * Xe, 0, zt), (0, 0, 1), "panel", "top", _FLIP)
        sides.append(i)
    hm, tm, mb = _u(r, 0.25, 0.45), _u(r, 0.016, 0.022), _u(r, 0.02, 0.1)
    xi = Xe - te / 2
    y1 = De / 2 - mb
    i = b.add_bar("modesty", "x", (-xi, y1 - tm, zt - hm), (xi, y1, zt))
    for sx, sd in zip((-1, 1), sides, strict=True):
        b.join(i, sd, (sx * xi, y1 - tm / 2, zt - hm / 2), (sx, 0, 0), "modesty", "panel", _FLIP)
    rail = r.random() < 0.4
    b.variant["rail"] = int(rail)
    if rail:  # a foot rail between the panels
        hs = _u(r, 0.03, 0.05)
        i = b.add_bar("rail", "x", (-xi, -hs / 2, 0.1), (xi, hs / 2, 0.1 + hs))
        for sx, sd in zip((-1, 1), sides, strict=True):
            b.join(i, sd, (sx * xi, 0, 0.1 + hs / 2), (sx, 0, 0), "rail", "panel", _FLIP)


@design("desk", "4-leg")
def _desk_4leg(b: _Build, r) -> None:
    W, D, H = _u(r, 1.0, 1.6), _u(r, 0.55, 0.8), _u(r, 0.72, 0.76)
    s = _u(r, 0.04, 0.07)
    style = _pick(r, ("square", "tapered", "round", "cone"))
    modesty = r.random() < 0.6
    b.variant.update(legs=style, modesty=int(modesty))
    _four_legs(
        b,
        r,
        L=W,
        W=D,
        H=H,
        t=_u(r, 0.022, 0.04),
        s=s,
        style=style,
        ox=_u(r, 0.0, 0.05),
        oy=_u(r, 0.0, 0.05),
        apron=True,
        ha=_u(r, 0.05, 0.09),
        ta=_u(r, 0.018, 0.022),
        stretch="none",
        zs=0.0,
        hs=0.0,
        corner=_u(r, 0.0, 0.02),
        back_panel=_u(r, 0.25, 0.4) if modesty else 0.0,
    )


@design("desk", "pedestal")
def _desk_pedestal(b: _Build, r) -> None:
    """A top on a side panel and a drawer pedestal (sides, bottom, back, drawers)."""
    W, D, H = _u(r, 1.1, 1.6), _u(r, 0.6, 0.8), _u(r, 0.72, 0.76)
    t, tp = _u(r, 0.022, 0.04), _u(r, 0.016, 0.022)
    inset = _u(r, 0.0, 0.04)
    zt = H - t
    side = _pick(r, (-1, 1))  # where the pedestal stands
    top = b.add(
        "top", _slab("rect", W / 2, D / 2, t, _u(r, 0.0, 0.02), 0.0), _translate(0, 0, H - t / 2)
    )
    De = D - 2 * inset
    Wp = _u(r, 0.38, 0.45)
    xo = side * (W / 2 - inset)  # pedestal's outer face
    xs = [xo - side * tp / 2, xo - side * (Wp - tp / 2)]  # pedestal side centres, outer first
    peds = []
    for xc in xs:
        i = b.add_bar("side", "x", (xc - tp / 2, -De / 2, 0.0), (xc + tp / 2, De / 2, zt))
        b.join(i, top, (xc, 0, zt), (0, 0, 1), "side", "top", _FLIP)
        peds.append(i)
    order = tuple(sorted(peds, key=lambda i: b.parts[i].target[0, 3]))
    xin = (Wp - 2 * tp) / 2
    xcen = (xs[0] + xs[1]) / 2
    zb, zb1 = _u(r, 0.02, 0.08), zt
    i = b.add_bar("bottom", "z", (xcen - xin, -De / 2, zb), (xcen + xin, De / 2 - tp, zb + tp))
    for sx, sd in zip((-1, 1), order, strict=True):
        b.join(i, sd, (xcen + sx * xin, 0, zb + tp / 2), (sx, 0, 0), "bottom", "side", _FLIP)
    i = b.add_bar("back", "y", (xcen - xin, De / 2 - tp, zb), (xcen + xin, De / 2, zb1))
    for sx, sd in zip((-1, 1), order, strict=True):
        b.join(
            i,
            sd,
            (xcen + sx * xin, De / 2 - tp / 2, (zb + zb1) / 2),
            (sx, 0, 0),
            "back",
            "side",
            _FLIP,
        )
    n = _pick(r, (2, 3, 3))
    _drawers(
        b,
        r,
        sides=order,
        xi=xin,
        x_c=xcen,
        y_front=-De / 2,
        y_back=De / 2 - tp,
        z0=zb + tp,
        z1=zb1,
        n=n,
        graduated=r.random() < 0.5,
        tf=_u(r, 0.016, 0.02),
        ow=Wp / 2 - 0.002,
        knobs=1,
    )
    # the panel leg at the other end, and a modesty panel between it and the pedestal
    te = _u(r, 0.018, 0.04)
    xl = -side * (W / 2 - inset - te / 2)
    leg = b.add_bar("panel", "x", (xl - te / 2, -De / 2, 0.0), (xl + te / 2, De / 2, zt))
    b.join(leg, top, (xl, 0, zt), (0, 0, 1), "panel", "top", _FLIP)
    hm, tm = _u(r, 0.25, 0.45), _u(r, 0.016, 0.022)
    xa, xb = xl + side * te / 2, xs[1] - side * tp / 2
    y1 = De / 2 - _u(r, 0.02, 0.08)
    i = b.add_bar("modesty", "x", (min(xa, xb), y1 - tm, zt - hm), (max(xa, xb), y1, zt))
    b.join(i, leg, (xa, y1 - tm / 2, zt - hm / 2), (-side, 0, 0), "modesty", "panel", _FLIP)
    b.join(i, peds[1], (xb, y1 - tm / 2, zt - hm / 2), (side, 0, 0), "modesty", "side", _FLIP)
    b.variant.update(pedestal="right" if side > 0 else "left", drawers=n)
