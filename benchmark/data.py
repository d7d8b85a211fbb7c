"""Reading a built dataset for the benchmark (layout: :mod:`builder.schema`).

:class:`BenchmarkData` opens one built version (``data/assembly2d/<version>/``) and
serves its tables, point clouds and drawings; :class:`PairSet` is a task's pair list on
one split, iterable as :class:`Sample` (pair, drawing, point cloud) and indexable like a
map-style ``torch.utils.data.Dataset``.

Efficiency: point-cloud shards are read once per request (only the needed rows kept)
and clouds and decoded drawings stay in a bounded in-memory cache, so the baselines of
one ``evaluate`` run share one read of the test split.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from builder import schema
from builder.errors import DatasetError
from builder.reader import DatasetReader

DEFAULT_DATA_ROOT = Path("data")
_VERSION_RE = re.compile(r"^(\d+)\.(\d+)\.(\d+)$")


def find_dataset(base: str | Path = DEFAULT_DATA_ROOT) -> Path:
    """The newest built dataset under ``base/assembly2d/<version>/`` (semantic version order).

    A folder counts as built when it holds ``dataset_info.json``.
    """
    base = Path(base)
    found = []
    for d in (base / schema.NAME).glob("*"):
        m = _VERSION_RE.match(d.name)
        if m and (d / "dataset_info.json").is_file():
            found.append((tuple(int(x) for x in m.groups()), d))
    if not found:
        raise DatasetError(
            f"no built dataset under {base / schema.NAME}/: run 'python -m builder build' "
            "or pass --data DIR"
        )
    return max(found)[1]


@dataclass(frozen=True)
class Sample:
    """One pair with its inputs.

    Attributes
    ----------
    index : int
        Position in the :class:`PairSet`.
    pair : dict
        The pair's row (columns of :data:`builder.schema.PAIRS`).
    image : (256, 256) uint8
        The drawing, grey levels (white background, dark lines).
    points : (2048, 3) float32
        The point cloud, in the drawn furniture's normalized frame.
    normals : (2048, 3) float32 or None
        Unit normals (``None`` when not requested).
    """

    index: int
    pair: dict
    image: np.ndarray
    points: np.ndarray
    normals: np.ndarray | None

    @property
    def pair_id(self) -> str:
        return self.pair["pair_id"]

    @property
    def label(self) -> int:
        return int(self.pair["label"])


#: :attr:`BenchmarkData.memo` key of the IKEA assets folder a run was given (``--assets``),
#: for tasks that extend the dataset from the meshes (``conformity-ivar``); absent: the
#: assets are found as the builder finds them (``$ASSEMBLY2D_ASSETS``, then the cache).
ASSETS_MEMO = "ikea-assets"


class BenchmarkData(DatasetReader):
    """One built dataset version for the benchmark: a :class:`builder.reader.DatasetReader`
    plus :attr:`memo`, derived data keyed by its producer (task pair lists, baseline
    features), shared by the baselines of one run."""

    def __init__(self, root: str | Path, *, cache_bytes: int = 1 << 30):
        super().__init__(root, cache_bytes=cache_bytes)
        self.memo: dict = {}


def group_order(inverse: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions sorted by their group, and where each group's run starts.

    Parameters
    ----------
    inverse : (n,) int
        Each position's group, in ``[0, n_groups)`` (``np.unique(..., return_inverse=True)``).
    n_groups : int

    Returns
    -------
    order : (n,) int64
        The positions, stably sorted by group (ascending within a group).
    bounds : (n_groups + 1,) int64
        Group ``g``'s positions are ``order[bounds[g]:bounds[g + 1]]``; a run of groups
        ``g0 .. g1 - 1`` is ``order[bounds[g0]:bounds[g1]]``.
    """
    inverse = np.asarray(inverse, np.int64)
    order = np.argsort(inverse, kind="stable")
    return order, np.searchsorted(inverse[order], np.arange(n_groups + 1)).astype(np.int64)


class PairSet:
    """A task's pairs on one split, sorted by ``pair_id``.

    Parameters
    ----------
    data : BenchmarkData
    frame : DataFrame
        Rows with the columns of :data:`builder.schema.PAIRS`.
    task, split : str
    """

    def __init__(self, data: BenchmarkData, frame: pd.DataFrame, *, task: str, split: str):
        self.data = data
        self.task = task
        self.split = split
        self.frame = frame.sort_values("pair_id", kind="stable").reset_index(drop=True)

    def __len__(self) -> int:
        return len(self.frame)

    def __repr__(self) -> str:
        return f"PairSet(task={self.task!r}, split={self.split!r}, n={len(self)})"

    @property
    def pair_ids(self) -> np.ndarray:
        """``(n,) object`` pair ids."""
        return self.frame["pair_id"].to_numpy()

    @property
    def labels(self) -> np.ndarray:
        """``(n,) int8`` labels (1: the cloud is the drawn furniture, complete and correct)."""
        return self.frame["label"].to_numpy(np.int8)

    def subset(self, indices) -> PairSet:
        """The pairs at ``indices`` (positions or a boolean mask), re-sorted by id."""
        idx = np.asarray(indices)
        rows = self.frame[idx] if idx.dtype == bool else self.frame.iloc[idx]
        return PairSet(self.data, rows, task=self.task, split=self.split)

    def clouds(self, *, normals: bool = False):
        """The distinct clouds of the pairs, each read once.

        Returns
        -------
        state_ids : (m,) object
            Distinct state ids, sorted.
        points : (m, 2048, 3) float32
        normals : (m, 2048, 3) float32 or None
        inverse : (n,) int64
            Row of each pair's cloud in ``points``.
        """
        state_ids, inverse = np.unique(self.frame["state_id"].to_numpy(str), return_inverse=True)
        pts, nrm = self.data.clouds(state_ids, normals=normals)
        return state_ids.astype(object), pts, nrm, inverse.astype(np.int64)

    def rows_by_state(self) -> tuple[np.ndarray, list[np.ndarray]]:
        """The pairs grouped by their cloud (a baseline that works a state at a time).

        Returns
        -------
        state_ids : (m,) str
            Distinct state ids, sorted.
        rows : list of m (k_i,) int64
            Positions of each state's pairs, ascending.
        """
        state_ids, inverse = np.unique(self.frame["state_id"].to_numpy(str), return_inverse=True)
        order, bounds = group_order(inverse, len(state_ids))
        return state_ids, [order[bounds[i]:bounds[i + 1]] for i in range(len(state_ids))]

    def __getitem__(self, i: int) -> Sample:
        row = self.frame.iloc[int(i)].to_dict()
        pts, nrm = self.data.clouds([row["state_id"]], normals=True)
        return Sample(int(i), row, self.data.image(row["view_id"]), pts[0], nrm[0])

    def iter_samples(self, *, normals: bool = True, chunk: int = 4096) -> Iterator[Sample]:
        """Samples in pair order; clouds are loaded a chunk of pairs at a time."""
        records = self.frame.to_dict("records")
        for start in range(0, len(records), chunk):
            part = records[start : start + chunk]
            pts, nrm = self.data.clouds([r["state_id"] for r in part], normals=normals)
            for k, r in enumerate(part):
                yield Sample(
                    start + k,
                    r,
                    self.data.image(r["view_id"]),
                    pts[k],
                    nrm[k] if nrm is not None else None,
                )

    def __iter__(self) -> Iterator[Sample]:
        return self.iter_samples()
