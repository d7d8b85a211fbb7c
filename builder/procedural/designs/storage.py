"""Storage designs: the bookcase (``carcass``) and the cabinets (``door``, then ``drawer``),
all built on :func:`builder.procedural.carcass._carcass`.
"""

from __future__ import annotations

import numpy as np

from builder.procedural.build import _FLIP, _Build
from builder.procedural.carcass import _carcass, _door, _drawers
from builder.procedural.draws import _pick, _u
from builder.procedural.mesh import (
    _mirror_x,
    _translate,
)
from builder.procedural.registry import design


@design("bookcase", "carcass")
def _bookcase(b: _Build, r) -> None:
    W, H, D = _u(r, 0.4, 1.2), _u(r, 0.8, 2.2), _u(r, 0.25, 0.4)
    tp = _u(r, 0.016, 0.025)
    base = _pick(r, ("plinth", "legs", "none"), p=(0.5, 0.25, 0.25))
    back = _pick(r, ("overlay", "inset", "none"), p=(0.45, 0.4, 0.15))
    spacing = _u(r, 0.25, 0.38)
    divider = W > 0.8 and r.random() < 0.5
    shelves = int(np.clip(round((H - 0.1) / spacing) - 1, 1, 3 if divider else 6))
    _carcass(
        b,
        r,
        W=W,
        H=H,
        D=D,
        tp=tp,
        base=base,
        top_kind=_pick(r, ("inset", "overlay")),
        back_kind=back,
        shelves=shelves,
        shelf_setback=_u(r, 0.0, 0.02),
        divider=divider,
    )


@design("cabinet", "door")
def _cabinet_door(b: _Build, r) -> None:
    W, H, D = _u(r, 0.4, 1.2), _u(r, 0.6, 1.8), _u(r, 0.35, 0.6)
    tp = _u(r, 0.016, 0.022)
    base = _pick(r, ("kick", "legs", "plinth"))
    back = _pick(r, ("inset", "overlay"))
    kick = (_u(r, 0.03, 0.06), _u(r, 0.08, 0.12)) if base == "kick" else (0.0, 0.0)
    shelves = int(np.clip(round(H / 0.35) - 1, 0, 3))
    c = _carcass(
        b,
        r,
        W=W,
        H=H,
        D=D,
        tp=tp,
        base=base,
        top_kind=_pick(r, ("inset", "overlay")),
        back_kind=back,
        shelves=shelves,
        shelf_setback=_u(r, 0.01, 0.03),
        kick=kick,
    )
    n = 2 if W > 0.6 or (W > 0.45 and r.random() < 0.3) else 1
    td, g = _u(r, 0.016, 0.022), 0.003
    z0 = b.parts[c["bottom"]].target[2, 3] - tp / 2
    top_part = b.parts[c["top"]]
    z1 = top_part.target[2, 3] - tp / 2 if top_part.vertices[:, 0].max() > c["xi"] + 1e-9 else H
    Hd = z1 - z0 - 2 * g
    handle = _pick(r, ("bar", "long", "knob"))
    hz = Hd * (_u(r, 0.75, 0.88) if H < 1.0 else _u(r, 0.35, 0.45))
    hd = _u(r, 0.03, 0.06)
    dw = (W - 2 * g - (n - 1) * g) / n
    hinges = (-1, 1) if n == 2 else (_pick(r, (-1, 1)),)
    local = None
    for k, hinge in enumerate(hinges):
        x_c = -W / 2 + g + dw / 2 + k * (dw + g) if n == 2 else 0.0
        if local is None:
            m = _door(dw, Hd, td, hinge, handle, hz, hd)
            cc = (m[0].min(0) + m[0].max(0)) / 2
            local = (m[0] - cc, m[1])
            mesh = local
        else:
            mesh = _mirror_x(local)  # the other door is the mirror image
            cc = cc * np.array([-1.0, 1.0, 1.0])
        i = b.add("door", mesh, _translate(x_c + cc[0], -D / 2 + cc[1], z0 + g + cc[2]))
        side = c["sides"][0 if hinge < 0 else 1]
        b.join(
            i,
            side,
            (hinge * (W / 2 - tp / 2), -D / 2, z0 + g + Hd / 2),
            (0, 1, 0),
            "door",
            "side",
            _FLIP,
        )
    b.variant.update(doors=n, handle=handle)


@design("cabinet", "drawer")
def _cabinet_drawer(b: _Build, r) -> None:
    W, H, D = _u(r, 0.4, 1.2), _u(r, 0.6, 1.4), _u(r, 0.38, 0.5)
    tp = _u(r, 0.016, 0.022)
    base = _pick(r, ("legs", "plinth", "none"))
    c = _carcass(
        b,
        r,
        W=W,
        H=H,
        D=D,
        tp=tp,
        base=base,
        top_kind=_pick(r, ("inset", "overlay")),
        back_kind="overlay",
        shelves=0,
        shelf_setback=0.0,
    )
    n = int(np.clip(round(H / 0.2), 3, 5))
    z0, z1 = c["z_in"]
    graduated = r.random() < 0.5
    _drawers(
        b,
        r,
        sides=c["sides"],
        xi=c["xi"],
        x_c=0.0,
        y_front=-D / 2,
        y_back=c["y_back"],
        z0=z0,
        z1=z1,
        n=n,
        graduated=graduated,
        tf=_u(r, 0.016, 0.02),
        ow=W / 2 - 0.002,
        knobs=_pick(r, (1, 2)),
    )
    b.variant.update(drawers=n, graduated=int(graduated))
