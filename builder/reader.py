"""The one reader of a built dataset (layout: :mod:`builder.schema`).

:class:`DatasetReader` opens one built version (``data/assembly2d/<version>/``) and
serves its tables, point clouds and drawings, checked against the schema. The torch
Datasets (:mod:`builder.data`) and the benchmark's data access
(:class:`benchmark.data.BenchmarkData`) both read through it.

Efficiency: point-cloud shards are read once per request (only the needed rows kept)
and clouds and decoded drawings stay in a bounded in-memory cache. A reader holds only
plain data (tables, arrays), so it pickles: DataLoader workers can be spawned.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from builder import schema
from builder.cache import LRUCache
from builder.errors import DatasetError


def _fixed_list_to_numpy(col: pa.ChunkedArray, path: Path, name: str) -> np.ndarray:
    """``(rows, N_POINTS, 3) float32`` from a fixed-size list column."""
    arr = col.combine_chunks()
    if arr.null_count or arr.flatten().null_count:
        raise DatasetError(f"{path}: column {name!r} has null entries")
    flat = arr.flatten().flatten().to_numpy(zero_copy_only=False)
    return flat.astype(np.float32, copy=False).reshape(len(arr), schema.N_POINTS, 3)


class DatasetReader:
    """One built dataset version, opened read-only: its tables, point clouds and drawings.

    Parameters
    ----------
    root : path
        The version folder (holding ``dataset_info.json`` and ``tables/``).
    cache_bytes : int
        Memory bound of the point-cloud cache (default 1 GiB: ~40k clouds).
    """

    def __init__(self, root: str | Path, *, cache_bytes: int = 1 << 30):
        self.root = Path(root)
        info_path = self.root / "dataset_info.json"
        if not info_path.is_file():
            raise DatasetError(f"{self.root}: not a built dataset (no dataset_info.json)")
        try:
            self.info = json.loads(info_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{info_path}: unreadable ({exc})") from None
        for key in ("name", "version", "fingerprint"):
            if not isinstance(self.info.get(key), str):
                raise DatasetError(f"{info_path}: missing string field {key!r}")
        self._clouds = LRUCache(cache_bytes)
        self._images = LRUCache(cache_bytes // 4)

    # ------------------------------------------------------------------ metadata
    @property
    def name(self) -> str:
        return self.info["name"]

    @property
    def version(self) -> str:
        return self.info["version"]

    @property
    def fingerprint(self) -> str:
        return self.info["fingerprint"]

    @property
    def version_seed(self) -> int:
        """The version's seed: its procedural furniture were generated with it (a
        procedural id names other furniture under another seed)."""
        return int(self.info.get("config", {}).get("seed", 0))

    def describe(self) -> dict:
        """Name, version, fingerprint and path, as recorded in results."""
        return {
            "name": self.name,
            "version": self.version,
            "fingerprint": self.fingerprint,
            "path": str(self.root),
        }

    # -------------------------------------------------------------------- tables
    def table(self, name: str) -> pd.DataFrame:
        """An index table (``furniture``, ``states``, ``views``, ``pairs``) as a DataFrame.

        Either layout (one file per split, or one file of a 1.0.0 / 2.0.0 build), split
        names of today; columns added after the dataset was built are filled in.
        """
        path = self.root / "tables" / name
        t = schema.read_table(self.root, name)
        added = schema.ADDED_COLUMNS.get(name, {})
        missing = [f.name for f in schema.TABLES[name]
                   if f.name not in t.column_names and f.name not in added]
        if missing:
            raise DatasetError(f"{path}: missing columns {', '.join(missing)}")
        df = t.to_pandas()
        for col, value in added.items():  # a dataset built before these columns existed
            if col not in df.columns:
                df[col] = np.nan if value is None else value
        return df

    @cached_property
    def furniture(self) -> pd.DataFrame:
        return self.table("furniture")

    @cached_property
    def states(self) -> pd.DataFrame:
        return self.table("states")

    @cached_property
    def views(self) -> pd.DataFrame:
        return self.table("views")

    @cached_property
    def pairs(self) -> pd.DataFrame:
        return self.table("pairs")

    @cached_property
    def _state_loc(self) -> pd.DataFrame:
        s = self.states.set_index("state_id")
        if not s.index.is_unique:
            raise DatasetError(f"{self.root}/tables/states.parquet: duplicate state ids")
        return s[["pointcloud_path", "pointcloud_row"]]

    @cached_property
    def _view_path(self) -> pd.Series:
        v = self.views.set_index("view_id")
        if not v.index.is_unique:
            raise DatasetError(f"{self.root}/tables/views.parquet: duplicate view ids")
        return v["path"]

    def azimuths(self, split: str) -> np.ndarray:
        """``(k,) int64`` azimuths (degrees) of the views rendered for a split, ascending."""
        v = self.views
        return np.unique(v.loc[v["split"] == split, "azimuth"].to_numpy(np.int64))

    # -------------------------------------------------------------- point clouds
    def clouds(
        self, state_ids: Sequence[str], *, normals: bool = False, cache: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Point clouds of states, in the given order.

        Each shard holding a missing state is read once (only the ``points``/``normals``
        columns, only the needed rows kept); results are cached unless ``cache`` is
        false (a one-off pass over a large split should not evict the test clouds).

        Returns
        -------
        points : (n, 2048, 3) float32
        normals : (n, 2048, 3) float32 or None
        """
        state_ids = list(state_ids)
        cols = ["points", "normals"] if normals else ["points"]
        got: dict = {}
        for s in dict.fromkeys(state_ids):
            for c in cols:
                v = self._clouds.get((s, c))
                if v is not None:
                    got[s, c] = v
        missing = [s for s in dict.fromkeys(state_ids) if any((s, c) not in got for c in cols)]
        if missing:
            fresh = self._read_clouds(missing, cols)
            got.update(fresh)
            if cache:
                for k, v in fresh.items():
                    self._clouds.put(k, v)
        out = []
        for c in cols:
            arr = np.empty((len(state_ids), schema.N_POINTS, 3), np.float32)
            for i, s in enumerate(state_ids):
                arr[i] = got[s, c]
            out.append(arr)
        return out[0], (out[1] if normals else None)

    def _read_clouds(self, state_ids: list[str], cols: list[str]) -> dict:
        loc = self._state_loc
        unknown = [s for s in state_ids if s not in loc.index]
        if unknown:
            raise DatasetError(
                f"{self.root}: {len(unknown)} state id(s) not in tables/states.parquet, "
                f"e.g. {unknown[0]!r}"
            )
        sub = loc.loc[state_ids]
        out: dict = {}
        for rel, group in sub.groupby("pointcloud_path", sort=True):
            path = self.root / rel
            try:
                t = pq.read_table(path, columns=["state_id", *cols])
            except (OSError, pa.ArrowException) as exc:
                raise DatasetError(f"{path}: unreadable point-cloud shard ({exc})") from None
            rows = group["pointcloud_row"].to_numpy(np.int64)
            if len(rows) and (rows.min() < 0 or rows.max() >= t.num_rows):
                raise DatasetError(f"{path}: row out of range for states {list(group.index)[:3]}")
            t = t.take(pa.array(rows))
            got = t.column("state_id").to_pylist()
            for want, have in zip(group.index, got, strict=True):
                if want != have:
                    raise DatasetError(
                        f"{path}: row holds state {have!r}, tables/states.parquet says {want!r}"
                    )
            for c in cols:
                arr = _fixed_list_to_numpy(t.column(c), path, c)
                for s, a in zip(group.index, arr, strict=True):
                    out[s, c] = a.copy()  # a copy: a cached view would pin the whole shard
        return out

    # ------------------------------------------------------------------ drawings
    def image(self, view_id: str) -> np.ndarray:
        """The drawing of a view: ``(256, 256) uint8`` grey levels (cached)."""
        img = self._images.get(view_id)
        if img is None:
            try:
                rel = self._view_path[view_id]
            except KeyError:
                raise DatasetError(
                    f"{self.root}: view {view_id!r} not in tables/views.parquet"
                ) from None
            path = self.root / rel
            img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise DatasetError(f"{path}: missing or unreadable drawing")
            self._images.put(view_id, img)
        return img
