"""Stool designs (``4-leg``, ``splayed``) and bench designs (``4-leg``, ``slab``,
``trestle``), registered in those orders.
"""

from __future__ import annotations

import math

import numpy as np

from builder import geometry
from builder.procedural.build import _FLIP, _SQUARE, _Build
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    _box,
    _column,
    _round,
    _translate,
    _union,
)
from builder.procedural.pieces import _four_legs, _slab, _trestle
from builder.procedural.registry import design


@design("stool", "4-leg")
def _stool_4leg(b: _Build, r) -> None:
    kind = _pick(r, ("low", "counter", "bar"))
    H = {"low": _u(r, 0.43, 0.48), "counter": _u(r, 0.6, 0.66), "bar": _u(r, 0.73, 0.78)}[kind]
    side = _u(r, 0.3, 0.4)
    s = _u(r, 0.03, 0.045)
    round_seat = r.random() < 0.5
    shape = "round" if round_seat else "rect"
    R = side / 2
    # a round seat keeps the legs' outer corners 15 mm inside its edge
    ox = R - (R - 0.015) / math.sqrt(2) if round_seat else _u(r, 0.0, 0.02)
    ox = round(ox, 3)
    zs = H - _u(r, 0.25, 0.32) if kind != "low" else _u(r, 0.12, 0.18)
    apron = r.random() < 0.6
    b.variant.update(kind=kind, seat=shape, apron=int(apron))
    _four_legs(
        b,
        r,
        L=side,
        W=side,
        H=H,
        t=_u(r, 0.025, 0.045),
        s=s,
        style="square",
        ox=ox,
        oy=ox,
        apron=apron,
        ha=_u(r, 0.04, 0.07),
        ta=_u(r, 0.018, 0.022),
        stretch="box" if kind != "low" or r.random() < 0.5 else "none",
        zs=zs,
        hs=round(s * _u(r, 0.55, 0.75), 3),
        top_role="seat",
        shape=shape,
        corner=_u(r, 0.0, 0.04),
        bevel=_pick(r, (0.0, 0.006)),
    )


@design("stool", "splayed")
def _stool_splayed(b: _Build, r) -> None:
    """A seat on three or four splayed legs (oblique prisms or cones, tops and feet level)."""
    kind = _pick(r, ("low", "counter", "bar"))
    H = {"low": _u(r, 0.43, 0.48), "counter": _u(r, 0.6, 0.66), "bar": _u(r, 0.73, 0.78)}[kind]
    n = _pick(r, (3, 4))
    R = _u(r, 0.15, 0.2)
    t = _u(r, 0.03, 0.05)
    round_legs = r.random() < 0.6
    s = _u(r, 0.03, 0.045)
    splay = math.radians(_u(r, 4.0, 10.0))
    shape = "round" if n == 3 or r.random() < 0.6 else "rect"
    seat = b.add(
        "seat",
        _slab(shape, R, R, t, _u(r, 0.0, 0.04), _pick(r, (0.0, 0.01))),
        _translate(0, 0, H - t / 2),
    )
    lz = H - t
    rt = R - s / 2 - _u(r, 0.015, 0.04) - (0.0 if shape == "rect" else 0.15 * R)
    off = lz * math.tan(splay)
    if round_legs:
        mesh = _round([(-lz / 2, off / 2, 0, s / 2 * 0.8), (lz / 2, -off / 2, 0, s / 2)])
        angles = None
    else:
        mesh = _column([(-lz / 2, off / 2, 0, s / 2, s / 2), (lz / 2, -off / 2, 0, s / 2, s / 2)])
        angles = _SQUARE
    phase = 90.0 if n == 3 else 45.0
    for k in range(n):
        ang = phase + k * 360.0 / n
        a = math.radians(ang)
        c = np.array([(rt + off / 2) * math.cos(a), (rt + off / 2) * math.sin(a), lz / 2])
        i = b.add("leg", mesh, _translate(*c) @ geometry.rot_z(ang))
        b.join(i, seat, (rt * math.cos(a), rt * math.sin(a), lz), (0, 0, 1), "leg", "seat", angles)
    b.variant.update(kind=kind, legs=n, seat=shape, round_legs=int(round_legs))


@design("bench", "4-leg")
def _bench_4leg(b: _Build, r) -> None:
    L, W, H = _u(r, 0.9, 1.8), _u(r, 0.28, 0.4), _u(r, 0.42, 0.48)
    s = _u(r, 0.04, 0.07)
    style = _pick(r, ("square", "square", "tapered", "cone"))
    stretch = _pick(r, ("none", "h", "sides")) if style == "square" else "none"
    b.variant.update(legs=style, stretchers=stretch)
    _four_legs(
        b,
        r,
        L=L,
        W=W,
        H=H,
        t=_u(r, 0.025, 0.05),
        s=s,
        style=style,
        ox=_u(r, 0.02, 0.15),
        oy=_u(r, 0.0, 0.03),
        apron=r.random() < 0.7,
        ha=_u(r, 0.05, 0.08),
        ta=_u(r, 0.018, 0.024),
        stretch=stretch,
        zs=_u(r, 0.1, 0.18),
        hs=round(s * _u(r, 0.5, 0.75), 3),
        top_role="seat",
        corner=_u(r, 0.0, 0.02),
    )


@design("bench", "slab")
def _bench_slab(b: _Build, r) -> None:
    """A seat on two identical slab ends with feet, an under-seat rail and an optional shelf."""
    L, W, H = _u(r, 0.9, 1.8), _u(r, 0.28, 0.4), _u(r, 0.42, 0.48)
    t, te = _u(r, 0.025, 0.05), _u(r, 0.025, 0.045)
    De = W - _u(r, 0.0, 0.04)
    Xe = L / 2 - _u(r, 0.0, 0.15) - te / 2
    zt = H - t
    feet = r.random() < 0.6
    hf, wf = _u(r, 0.04, 0.1), _u(r, 0.05, 0.09)
    seat = b.add(
        "seat",
        _slab("rect", L / 2, W / 2, t, _u(r, 0.0, 0.03), _pick(r, (0.0, 0.008))),
        _translate(0, 0, H - t / 2),
    )
    if feet:
        end = _union(
            _box((-te / 2, -De / 2, hf), (te / 2, De / 2, zt)),
            _box((-te / 2, -De / 2, 0.0), (te / 2, -De / 2 + wf, hf)),
            _box((-te / 2, De / 2 - wf, 0.0), (te / 2, De / 2, hf)),
        )
        end = (end[0] - (0, 0, zt / 2), end[1])
    else:
        end = _box((-te / 2, -De / 2, -zt / 2), (te / 2, De / 2, zt / 2))
    ends = []
    for sx in (-1, 1):
        i = b.add("end", end, _translate(sx * Xe, 0, zt / 2) @ geometry.rot_z(90.0 + 90 * sx))
        b.join(i, seat, (sx * Xe, 0, zt), (0, 0, 1), "end", "seat", _FLIP)
        ends.append(i)
    ha, ta = _u(r, 0.05, 0.09), _u(r, 0.018, 0.025)
    xi = Xe - te / 2
    i = b.add_bar("rail", "x", (-xi, -ta / 2, zt - ha), (xi, ta / 2, zt))
    for sx, e in zip((-1, 1), ends, strict=True):
        b.join(i, e, (sx * xi, 0, zt - ha / 2), (sx, 0, 0), "rail", "end", _FLIP)
    shelf = r.random() < 0.5
    if shelf:
        ts, zs = _u(r, 0.016, 0.025), _u(r, 0.1, 0.2)
        zs = max(zs, hf + 0.01)
        i = b.add_bar("shelf", "z", (-xi, -De / 2 + 0.01, zs), (xi, De / 2 - 0.01, zs + ts))
        for sx, e in zip((-1, 1), ends, strict=True):
            b.join(i, e, (sx * xi, 0, zs + ts / 2), (sx, 0, 0), "shelf", "end", _FLIP)
    b.variant.update(feet=int(feet), shelf=int(shelf))


@design("bench", "trestle")
def _bench_trestle(b: _Build, r) -> None:
    _trestle(
        b,
        r,
        L=_u(r, 1.0, 1.8),
        W=_u(r, 0.3, 0.4),
        H=_u(r, 0.42, 0.48),
        t=_u(r, 0.03, 0.05),
        top_role="seat",
        bench=True,
    )
