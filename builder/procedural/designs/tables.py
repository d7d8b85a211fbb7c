"""Table designs: ``4-leg`` (dining, coffee, console), ``pedestal`` (a column on feet or a
disc) and ``trestle``, registered in that order.
"""

from __future__ import annotations

import math

import numpy as np

from builder.procedural.build import _FLIP, _SQUARE, _Build
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    _box,
    _column,
    _ellipse,
    _loft,
    _round,
    _translate,
    _union,
)
from builder.procedural.pieces import _four_legs, _slab, _trestle
from builder.procedural.registry import design


def _top_shape(r) -> tuple[str, float, float]:
    shape = "rect"
    corner = _pick(r, (0.0, _u(r, 0.005, 0.02), _u(r, 0.03, 0.1)), p=(0.4, 0.4, 0.2))
    bevel = _pick(r, (0.0, _u(r, 0.005, 0.015)), p=(0.6, 0.4))
    return shape, corner, bevel


@design("table", "4-leg")
def _table_4leg(b: _Build, r) -> None:
    kind = _pick(r, ("dining", "coffee", "console"), p=(0.55, 0.3, 0.15))
    if kind == "dining":
        H, L = _u(r, 0.72, 0.77), _u(r, 0.9, 2.0)
        W = L if r.random() < 0.15 and L < 1.1 else _u(r, 0.7, min(1.0, L))
        s, t = _u(r, 0.045, 0.09), _u(r, 0.02, 0.045)
    elif kind == "coffee":
        H, L, W = _u(r, 0.40, 0.48), _u(r, 0.8, 1.3), _u(r, 0.5, 0.75)
        s, t = _u(r, 0.035, 0.06), _u(r, 0.018, 0.04)
    else:
        H, L, W = _u(r, 0.75, 0.8), _u(r, 0.9, 1.4), _u(r, 0.3, 0.45)
        s, t = _u(r, 0.03, 0.05), _u(r, 0.018, 0.03)
    style = _pick(
        r, ("square", "tapered", "round", "cone", "turned"), p=(0.3, 0.25, 0.15, 0.15, 0.15)
    )
    apron = kind != "coffee" or r.random() < 0.5
    ta = _u(r, 0.018, 0.024)
    ha = _u(r, 0.06, min(0.11, 0.2 * H))
    stretch = "none"
    shelf = False
    if style == "square":
        opts = ("none", "h", "box") if kind != "coffee" else ("none", "box")
        stretch = _pick(r, opts)
        shelf = kind == "coffee" and stretch == "box" and r.random() < 0.6
        if shelf:
            stretch = "long"
    shape, corner, bevel = _top_shape(r)
    b.variant.update(kind=kind, legs=style, apron=int(apron), stretchers=stretch)
    _four_legs(
        b,
        r,
        L=L,
        W=W,
        H=H,
        t=t,
        s=s,
        style=style,
        ox=_u(r, 0.0, 0.08),
        oy=_u(r, 0.0, 0.08),
        apron=apron,
        ha=ha,
        ta=ta,
        stretch=stretch,
        zs=_u(r, 0.12, 0.22) * H / 0.75,
        hs=round(s * _u(r, 0.5, 0.8), 3),
        shelf=shelf,
        shape=shape,
        corner=corner,
        bevel=bevel,
    )


def _pedestal(b: _Build, r, *, H, hx, hy, t, shape, top_role="top") -> None:
    """A top on a turned column standing on radiating feet or a disc base."""
    rc = _u(r, 0.035, 0.065) * (1.0 if max(hx, hy) > 0.4 else 0.8)
    base = _pick(r, ("feet", "feet", "disc"))
    plate = _pick(r, ("round", "square", "none"))
    tp = _u(r, 0.018, 0.025) if plate != "none" else 0.0
    ps = max(2.4 * rc, _u(r, 0.22, 0.4) * min(hx, hy) * 2 / 0.8)
    top = b.add(
        top_role,
        _slab(
            shape, hx, hy, t, 0.0 if shape != "rect" else _u(r, 0.0, 0.05), _pick(r, (0.0, 0.008))
        ),
        _translate(0, 0, H - t / 2),
    )
    z_top = H - t - tp  # column top
    if plate != "none":
        pm = (
            _round([(-tp / 2, 0, 0, ps / 2), (tp / 2, 0, 0, ps / 2)], n=32)
            if plate == "round"
            else _box((-ps / 2,) * 2 + (-tp / 2,), (ps / 2,) * 2 + (tp / 2,))
        )
        pl = b.add("plate", pm, _translate(0, 0, H - t - tp / 2))
        b.join(
            pl,
            top,
            (0, 0, H - t),
            (0, 0, 1),
            "plate",
            top_role,
            None if plate == "round" else _SQUARE,
        )
        under = pl
    else:
        under = top
    if base == "feet":
        nf = _pick(r, (4, 4, 3))
        hb = _u(r, 0.07, 0.11)
        m = 4 if nf == 4 else 6  # feet on every face of a square block, every other of a hexagon
        ap = rc * _u(r, 1.05, 1.3)  # block apothem
        circ = ap / math.cos(math.pi / m)
        phase = _pick(r, (0.0, 45.0)) if nf == 4 else 90.0
        block = _loft([_ellipse(z, 0, 0, circ, n=m, phase=phase + 180.0 / m) for z in (0.0, hb)])
        z0 = hb
    else:
        Rb, tb = _u(r, 0.18, 0.3) * max(hx, hy) / 0.45, _u(r, 0.025, 0.04)
        Rb = max(Rb, 3 * rc)
        disc = b.add(
            "base",
            _round([(-tb / 2, 0, 0, Rb * 0.97), (tb / 4, 0, 0, Rb), (tb / 2, 0, 0, Rb)], n=48),
            _translate(0, 0, tb / 2),
        )
        z0 = tb
    span = z_top - z0
    prof = _pick(r, ("straight", "tapered", "turned", "baluster"))
    shape_pts = {
        "straight": [(0.0, 1.0), (1.0, 1.0)],
        "tapered": [(0.0, 1.0), (1.0, _u(r, 0.6, 0.8))],
        "turned": [
            (0.0, 1.0),
            (0.06, 1.0),
            (0.1, 0.7),
            (0.5, 0.6),
            (0.85, 0.7),
            (0.9, 0.9),
            (1.0, 0.9),
        ],
        "baluster": [(0.0, 0.9), (0.05, 1.0), (0.3, 1.0), (0.6, 0.55), (0.95, 0.6), (1.0, 0.75)],
    }[prof]
    shaft = _round([(z0 + fz * span, 0, 0, fr * rc) for fz, fr in shape_pts])
    col_mesh = _union(shaft, block) if base == "feet" else shaft
    col = b.add_world("column", col_mesh)
    b.join(
        col,
        under,
        (0, 0, z_top),
        (0, 0, 1),
        "column",
        "plate" if plate != "none" else top_role,
        None,
    )
    b.variant.update(base=base, plate=plate, column=prof)
    if base == "disc":
        b.join(col, disc, (0, 0, z0), (0, 0, -1), "column", "base", None)
        return
    reach = max(0.6 * max(hx, hy), 0.25) * _u(r, 0.85, 1.0)
    lf = reach - ap
    hr, ht = hb * _u(r, 0.8, 1.0), _u(r, 0.02, 0.035)
    wf = min(_u(r, 0.04, 0.07), 2 * ap * math.tan(math.pi / m) * 0.9)
    curve = _u(r, 1.5, 3.0)
    rings = []
    for u in np.linspace(0, 1, 6):
        hu = ht + (hr - ht) * (1 - u) ** curve
        w = wf * (1 - 0.25 * u)
        rings.append((lf * (u - 0.5), -hr / 2 + hu / 2, 0.0, hu / 2, w / 2))
    foot_mesh = _column(rings)
    for k in range(nf):
        ang = math.radians(phase + k * 360.0 / nf)
        d = np.array([math.cos(ang), math.sin(ang), 0.0])
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = (0, 0, 1), np.cross(d, (0, 0, 1)), d
        pose[:3, 3] = d * (ap + lf / 2) + (0, 0, hr / 2)
        foot = b.add("foot", foot_mesh, pose)
        b.join(foot, col, d * ap + (0, 0, hr / 2), -d, "foot", "column", _FLIP)


@design("table", "pedestal")
def _table_pedestal(b: _Build, r) -> None:
    kind = _pick(r, ("dining", "bistro"), p=(0.7, 0.3))
    if kind == "dining":
        H = _u(r, 0.72, 0.76)
        shape = _pick(r, ("round", "round", "rect", "oval"))
        if shape == "round":
            hx = hy = _u(r, 0.6, 1.2) / 2
        elif shape == "rect":
            hx = hy = _u(r, 0.6, 0.9) / 2
        else:
            hx, hy = _u(r, 1.0, 1.4) / 2, _u(r, 0.7, 0.95) / 2
    else:
        H, shape = _u(r, 0.98, 1.06), _pick(r, ("round", "rect"))
        hx = hy = _u(r, 0.55, 0.7) / 2
    b.variant.update(kind=kind, top=shape)
    _pedestal(b, r, H=H, hx=hx, hy=hy, t=_u(r, 0.02, 0.04), shape=shape)


@design("table", "trestle")
def _table_trestle(b: _Build, r) -> None:
    L, W = _u(r, 1.4, 2.4), _u(r, 0.75, 1.0)
    _trestle(b, r, L=L, W=W, H=_u(r, 0.72, 0.77), t=_u(r, 0.03, 0.05))
