"""The pairs' view reader (builder.pairs): read once, the same from a thread pool."""

import cv2
import numpy as np
import pytest

from builder import difficulty
from builder.errors import DatasetError
from builder.pairs import _ViewDrawings


def _views(tmp_path, n=6):
    rng = np.random.default_rng(0)
    paths = []
    for i in range(n):
        img = np.full((64, 64), 255, np.uint8)
        a, b = rng.integers(4, 60, size=(2, 2))
        cv2.line(img, tuple(map(int, a)), tuple(map(int, b)), 0, 2)
        cv2.rectangle(img, (10 + i, 12), (40, 50 - i), 0, 1)
        rel = f"views/{i:03d}.png"
        (tmp_path / "views").mkdir(exist_ok=True)
        cv2.imwrite(str(tmp_path / rel), img)
        paths.append(rel)
    return paths


def test_prefetched_views_are_the_ones_read_one_by_one(tmp_path):
    paths = _views(tmp_path)
    alone = _ViewDrawings(tmp_path)
    want = [alone.get(p) for p in paths]
    pooled = _ViewDrawings(tmp_path)
    pooled.prefetch(paths + paths[:2], workers=3)  # repeats are read once
    assert sorted(pooled._memo) == sorted(paths)
    for p, w in zip(paths, want, strict=True):
        got = pooled.get(p)
        assert difficulty.compare_packed(got, want[0]) == difficulty.compare_packed(w, want[0])
        assert np.array_equal(got.lines, w.lines) and np.array_equal(got.near, w.near)


def test_an_unreadable_view_names_its_file(tmp_path):
    paths = _views(tmp_path, 2)
    (tmp_path / "views" / "bad.png").write_bytes(b"not a png")
    with pytest.raises(DatasetError, match="bad.png"):
        _ViewDrawings(tmp_path).prefetch(paths + ["views/bad.png"], workers=2)
