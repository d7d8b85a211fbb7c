"""A byte-bounded least-recently-used cache of numpy arrays (or tuples of them, or
any value with an ``nbytes``).

Shared by the dataset reader (clouds, drawings), the line renderer (posed parts and
their world-frame Embree scenes), the miner's cheap outline (projected hulls) and the
silhouette baseline (masks).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np


def _nbytes(value) -> int:
    # a tuple of arrays, or anything with an ``nbytes`` (an array, a render scene)
    return sum(v.nbytes for v in value) if isinstance(value, tuple) else value.nbytes


class LRUCache:
    """A byte-bounded least-recently-used cache of numpy arrays, tuples of arrays, or
    values with an ``nbytes`` (their size in bytes).

    Parameters
    ----------
    max_bytes : int
        Entries are dropped, least recently used first, while the values' bytes exceed
        this (the newest entry is always kept).
    """

    def __init__(self, max_bytes: int):
        self.max_bytes = max_bytes
        self.nbytes = 0
        self._d: OrderedDict = OrderedDict()

    def __len__(self) -> int:
        return len(self._d)

    def get(self, key):
        v = self._d.get(key)
        if v is not None:
            self._d.move_to_end(key)
        return v

    def put(self, key, value: np.ndarray | tuple) -> None:
        if key in self._d:
            return
        self._d[key] = value
        self.nbytes += _nbytes(value)
        while self.nbytes > self.max_bytes and len(self._d) > 1:
            _, old = self._d.popitem(last=False)
            self.nbytes -= _nbytes(old)
