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
import torch
from torch.utils.data import Dataset

from builder import schema
from builder.reader import DatasetReader


def _check_split(split: str | None, optional: bool) -> str | None:
    """Today's name of a split (``val`` is ``validation``); ``None`` if optional and absent."""
    if split is None and optional:
        return None
    return schema.split_name(str(split))


class StatesDataset(Dataset):
    """Assembly states with their point clouds.

    Items: ``{"state_id", "furniture_id", "label", "kind", "points": (2048, 3) float32,
    "normals": (2048, 3) float32}`` (arrays as torch tensors).
    """

    def __init__(self, root: str | Path, split: str | None = None):
        split = _check_split(split, optional=True)
        self.reader = DatasetReader(root)
        self.root = self.reader.root
        states = self.reader.states
        self.states = states if split is None else states[states.split == split]
        self.states = self.states.reset_index(drop=True)

    def __len__(self) -> int:
        return len(self.states)

    def __getitem__(self, i: int) -> dict:
        row = self.states.iloc[i]
        pts, nrm = self.reader.clouds([row.state_id], normals=True)
        return {
            "state_id": row.state_id,
            "furniture_id": row.furniture_id,
            "label": int(row.label),
            "kind": row.kind,
            "points": torch.from_numpy(pts[0]),
            "normals": torch.from_numpy(nrm[0]),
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
        split = _check_split(split, optional=False)
        self.reader = DatasetReader(root)
        self.root = self.reader.root
        pairs = self.reader.pairs
        pairs = pairs[pairs.split == split]
        self.pairs = (pairs[pairs.hard] if hard else pairs).reset_index(drop=True)

    def __len__(self) -> int:
        return len(self.pairs)

    def image(self, view_id: str) -> np.ndarray:
        """The drawing of a view, ``(H, W) uint8``."""
        return self.reader.image(view_id)

    def __getitem__(self, i: int) -> dict:
        row = self.pairs.iloc[i]
        pts, nrm = self.reader.clouds([row.state_id], normals=True)
        return {
            "pair_id": row.pair_id,
            "label": int(row.label),
            "negative_kind": row.negative_kind,
            "image": torch.from_numpy(self.image(row.view_id).copy()),
            "points": torch.from_numpy(pts[0]),
            "normals": torch.from_numpy(nrm[0]),
        }
