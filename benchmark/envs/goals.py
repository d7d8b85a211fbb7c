"""Goal drawings of the assembly environment: the manual view of the complete
furniture, memoized across environments of one furniture."""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

from builder.render import render_furniture

_GOALS: OrderedDict = OrderedDict()  # goal drawings, shared by envs of one furniture
_GOALS_MAX = 64


def _geometry_digest(f) -> str:
    h = hashlib.sha256(f.id.encode())
    for p in f.parts:
        h.update(np.ascontiguousarray(p.vertices, np.float64).tobytes())
        h.update(np.ascontiguousarray(p.faces, np.int64).tobytes())
        h.update(np.ascontiguousarray(p.target, np.float64).tobytes())
    return h.hexdigest()


def goal_drawing(f, azimuth: float, size: int) -> np.ndarray:
    """The manual view of the complete furniture, ``(size, size) uint8``, memoized."""
    key = (_geometry_digest(f), float(azimuth), int(size))
    img = _GOALS.get(key)
    if img is None:
        img = render_furniture(f, float(azimuth), size=int(size))
        img.setflags(write=False)
        _GOALS[key] = img
        while len(_GOALS) > _GOALS_MAX:
            _GOALS.popitem(last=False)
    return img
