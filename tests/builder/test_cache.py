"""The byte-bounded LRU cache shared by the reader, the renderer and the miner."""

from __future__ import annotations

import numpy as np

from builder.cache import LRUCache


def test_bounded_by_bytes_least_recently_used_first():
    c = LRUCache(max_bytes=3 * 800)
    for k in range(3):
        c.put(k, np.zeros(100))  # 800 bytes each
    assert c.get(0) is not None  # 0 is now the most recently used
    c.put(3, np.zeros(100))
    assert c.get(1) is None and c.get(0) is not None and len(c) == 3
    assert c.nbytes == 2400


def test_tuples_of_arrays_count_all_their_bytes():
    c = LRUCache(max_bytes=1000)
    c.put("a", (np.zeros(50), np.zeros(50)))  # 800 bytes in all
    assert c.nbytes == 800
    c.put("b", (np.zeros(25), np.zeros(25)))  # 400: over the bound, "a" goes
    assert c.get("a") is None and c.nbytes == 400
    big = np.zeros(1000)
    c.put("c", big)  # larger than the bound: kept alone, never an empty cache
    assert c.get("c") is big and len(c) == 1
