"""The two draws every design makes from its parameter generator: a dimension
(uniform, rounded to the millimetre) and a choice among options.
"""

from __future__ import annotations

import numpy as np


def _u(r: np.random.Generator, lo: float, hi: float) -> float:
    """A dimension drawn uniformly in ``[lo, hi]``, rounded to the millimetre."""
    return round(float(r.uniform(lo, hi)), 3)


def _pick(r: np.random.Generator, options, p=None):
    return options[int(r.choice(len(options), p=p))]
