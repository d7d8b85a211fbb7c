"""Loaders for consumers of a built dataset: torch ``Dataset`` classes.

>>> from builder.data import PairsDataset, StatesDataset
>>> pairs = PairsDataset("data/assembly2d/1.1.0", split="train")
>>> item = pairs[0]   # {"image": (256, 256) uint8, "points": (2048, 3) float32, ...}

Views also form a ``torchvision.datasets.ImageFolder`` tree:
``ImageFolder("data/assembly2d/1.1.0/views/train")`` gives one class per furniture class.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import torch
from torch.utils.data import Dataset

from builder import schema
from builder.errors import DatasetError


def _root(root: str | Path) -> Path:
    root = Path(root)
    if not schema.table_paths(root, "states"):
        raise DatasetError(f"{root}: not a built dataset (no tables/states)")
    return root


class _Clouds:
    """Point clouds by state id, each shard read once (lazily)."""

    def __init__(self, root: Path, states: pd.DataFrame):
        self.root = root
        self.where = dict(
            zip(
                states.state_id,
                zip(states.pointcloud_path, states.pointcloud_row, strict=True),
                strict=True,
            )
        )
        self._shards: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def get(self, state_id: str) -> tuple[np.ndarray, np.ndarray]:
        path, row = self.where[state_id]
        if path not in self._shards:
            t = pq.read_table(self.root / path, columns=["points", "normals"])
            n = schema.N_POINTS
            pts = np.asarray(t.column("points").combine_chunks().flatten().flatten())
            nrm = np.asarray(t.column("normals").combine_chunks().flatten().flatten())
            self._shards[path] = (pts.reshape(-1, n, 3), nrm.reshape(-1, n, 3))
        pts, nrm = self._shards[path]
        return pts[row], nrm[row]


class StatesDataset(Dataset):
    """Assembly states with their point clouds.

    Items: ``{"state_id", "furniture_id", "label", "kind", "points": (2048, 3) float32,
    "normals": (2048, 3) float32}`` (arrays as torch tensors).
    """

    def __init__(self, root: str | Path, split: str | None = None):
        self.root = _root(root)
        states = schema.read_table(self.root, "states").to_pandas()
        if split is not None:
            states = states[states.split == schema.split_name(split)]
        self.states = states
        self.states = self.states.reset_index(drop=True)
        self._clouds = _Clouds(self.root, self.states)

    def __len__(self) -> int:
        return len(self.states)

    def __getitem__(self, i: int) -> dict:
        row = self.states.iloc[i]
        pts, nrm = self._clouds.get(row.state_id)
        return {
            "state_id": row.state_id,
            "furniture_id": row.furniture_id,
            "label": int(row.label),
            "kind": row.kind,
            "points": torch.from_numpy(pts.copy()),
            "normals": torch.from_numpy(nrm.copy()),
        }


class PairsDataset(Dataset):
    """Benchmark pairs: a manual view and a point cloud, label 1 iff they conform.

    Parameters
    ----------
    root : dataset folder
    split : ``train``, ``validation`` (alias ``val``) or ``test``
    hard : only the hard tier when True

    Items: ``{"pair_id", "label", "negative_kind", "image": (H, W) uint8,
    "points": (2048, 3) float32, "normals": (2048, 3) float32}``.
    """

    def __init__(self, root: str | Path, split: str, hard: bool = False):
        import cv2

        self._cv2 = cv2
        self.root = _root(root)
        pairs = schema.read_table(self.root, "pairs").to_pandas()
        pairs = pairs[pairs.split == schema.split_name(split)]
        self.pairs = (pairs[pairs.hard] if hard else pairs).reset_index(drop=True)
        views = schema.read_table(self.root, "views").to_pandas()
        self.view_path = dict(zip(views.view_id, views.path, strict=True))
        states = schema.read_table(self.root, "states").to_pandas()
        self._clouds = _Clouds(self.root, states)
        self._images: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.pairs)

    def image(self, view_id: str) -> np.ndarray:
        if view_id not in self._images:
            path = self.root / self.view_path[view_id]
            img = self._cv2.imread(str(path), self._cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise DatasetError(f"{path}: unreadable view")
            self._images[view_id] = img
        return self._images[view_id]

    def __getitem__(self, i: int) -> dict:
        row = self.pairs.iloc[i]
        pts, nrm = self._clouds.get(row.state_id)
        return {
            "pair_id": row.pair_id,
            "label": int(row.label),
            "negative_kind": row.negative_kind,
            "image": torch.from_numpy(self.image(row.view_id).copy()),
            "points": torch.from_numpy(pts.copy()),
            "normals": torch.from_numpy(nrm.copy()),
        }
