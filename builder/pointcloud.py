"""Point clouds of assembly states and their Parquet shards.

A state's cloud is sampled by area on the union of its placed parts' surfaces and
expressed in the *complete* furniture's normalized frame
(:attr:`builder.furniture.Furniture.normalization`), so a lone leg stays small and
in place. Shards follow :data:`builder.schema.POINTCLOUDS` (fixed-size list columns,
one row per state) and are written byte-deterministically.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from builder import sample
from builder.errors import DatasetError
from builder.schema import N_POINTS, POINTCLOUDS
from builder.store import atomic_path

#: Rows per Parquet row group (about 6 MB uncompressed): small enough to stream,
#: fixed so the bytes do not depend on how many rows a shard has.
ROW_GROUP_ROWS = 128
COMPRESSION = "zstd"
COMPRESSION_LEVEL = 3


def _part_surface(part) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles ``(m, 3, 3)``, cumulative areas ``(m,)`` and unit normals ``(m, 3)``.

    In the part frame; cached on the part itself (not in a global cache), so it goes
    away with the furniture.
    """
    cached = part.__dict__.get("_surface")
    if cached is None:
        areas, normals = sample.face_areas_normals(part.vertices, part.faces)
        cached = (part.vertices[part.faces], np.cumsum(areas), normals)
        part.__dict__["_surface"] = cached
    return cached


def sample_state(furniture, state, n: int = N_POINTS, rng: np.random.Generator | None = None):
    """Sample a state's surface by area, in the complete furniture's normalized frame.

    Parameters
    ----------
    furniture : builder.furniture.Furniture
    state : builder.states.AssemblyState
    n : int
        Number of points.
    rng : numpy.random.Generator
        Seed it from ``rng_for(version_seed, state.id, "points")``; same generator
        state, same points.

    Returns
    -------
    points : (n, 3) float32
    normals : (n, 3) float32
        Unit normals of the sampled triangles (outward as the meshes are wound).
    """
    if rng is None:
        raise TypeError("sample_state needs an explicit numpy.random.Generator")
    if not state.placed:
        raise DatasetError(f"state {state.id!r}: no placed parts to sample")
    surfaces = [_part_surface(furniture.parts[i]) for i in state.placed]
    # one uniform draw per point over the union's total area (the normalization is a
    # similarity, so part-frame areas weigh the same); it picks the part, then the face
    totals = np.array([s[1][-1] for s in surfaces])
    ends = np.cumsum(totals)
    r = rng.random(n) * ends[-1]
    u = rng.random((n, 2))
    flip = u.sum(axis=1) > 1.0
    u[flip] = 1.0 - u[flip]
    which = np.minimum(np.searchsorted(ends, r, side="right"), len(ends) - 1)
    r -= ends[which] - totals[which]

    local = np.empty((n, 3))
    local_n = np.empty((n, 3))
    for slot, (tri_all, cdf, normals_all) in enumerate(surfaces):
        mask = which == slot
        face = np.minimum(np.searchsorted(cdf, r[mask], side="right"), len(cdf) - 1)
        tri, w = tri_all[face], u[mask]
        local[mask] = (
            tri[:, 0] + w[:, :1] * (tri[:, 1] - tri[:, 0]) + w[:, 1:] * (tri[:, 2] - tri[:, 0])
        )
        local_n[mask] = normals_all[face]

    full = furniture.normalization @ np.asarray(state.poses, dtype=np.float64)  # (k, 4, 4)
    rot, shift = full[which, :3, :3], full[which, :3, 3]
    points = np.einsum("nij,nj->ni", rot, local) + shift
    scale = float(furniture.normalization[0, 0])
    normals = np.einsum("nij,nj->ni", rot, local_n) / scale
    return points.astype(np.float32), normals.astype(np.float32)


def _fixed_list(values: np.ndarray, n: int) -> pa.Array:
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1), pa.float32())
    inner = pa.FixedSizeListArray.from_arrays(flat, 3)
    return pa.FixedSizeListArray.from_arrays(inner, n)


def to_table(rows: Iterable[Mapping]) -> pa.Table:
    """A :data:`POINTCLOUDS` table from rows.

    Parameters
    ----------
    rows : iterable of mapping
        Each with ``state_id`` (str), ``furniture_id`` (str), ``label`` (int),
        ``points`` and ``normals`` (``(N_POINTS, 3)`` float32).
    """
    rows = list(rows)
    for r in rows:
        for key in ("points", "normals"):
            shape = np.shape(r[key])
            if shape != (N_POINTS, 3):
                raise DatasetError(
                    f"state {r['state_id']!r}: {key} has shape {shape}, expected ({N_POINTS}, 3)"
                )
    points = np.stack([r["points"] for r in rows]) if rows else np.zeros((0, N_POINTS, 3))
    normals = np.stack([r["normals"] for r in rows]) if rows else np.zeros((0, N_POINTS, 3))
    columns = [
        pa.array([str(r["state_id"]) for r in rows], pa.string()),
        pa.array([str(r["furniture_id"]) for r in rows], pa.string()),
        pa.array([int(r["label"]) for r in rows], pa.int8()),
        _fixed_list(points, N_POINTS),
        _fixed_list(normals, N_POINTS),
    ]
    return pa.Table.from_arrays(columns, schema=POINTCLOUDS)


def write_shard(path: str | Path, rows: Iterable[Mapping]) -> Path:
    """Write one Parquet shard of point clouds, atomically and byte-deterministically.

    Every writer option that affects the bytes is pinned (format version, page
    layout, compression and level, row-group size); Parquet holds no timestamps,
    only the writing library's version string.

    Parameters
    ----------
    path : path-like
        Destination ``.parquet`` file.
    rows : iterable of mapping
        See :func:`to_table`.
    """
    table = to_table(rows)
    path = Path(path)
    with atomic_path(path) as tmp:
        pq.write_table(
            table,
            tmp,
            row_group_size=ROW_GROUP_ROWS,
            compression=COMPRESSION,
            compression_level=COMPRESSION_LEVEL,
            use_dictionary=["state_id", "furniture_id"],
            # plain floats: dictionary pages bloat random coordinates, and byte-stream
            # split measured no smaller on these clouds
            write_statistics=["state_id", "furniture_id", "label"],
            version="2.6",
            data_page_version="1.0",
            write_page_index=False,
            write_page_checksum=False,
        )
    return path


def read_shard(path: str | Path, columns: list[str] | None = None) -> pa.Table:
    """Read a shard written by :func:`write_shard`, checking its schema.

    Raises
    ------
    DatasetError
        The file is missing, unreadable or has another schema.
    """
    path = Path(path)
    try:
        table = pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException) as exc:
        raise DatasetError(f"{path}: not a readable point-cloud shard ({exc})") from exc
    expected = (
        POINTCLOUDS if columns is None else pa.schema([POINTCLOUDS.field(c) for c in columns])
    )
    if not table.schema.remove_metadata().equals(expected):
        raise DatasetError(f"{path}: schema differs from POINTCLOUDS: {table.schema}")
    return table


def column_array(table: pa.Table, column: str = "points") -> np.ndarray:
    """A fixed-size list column as one array.

    Returns
    -------
    values : (rows, N_POINTS, 3) float32
    """
    col = table.column(column).combine_chunks()
    flat = col.flatten().flatten().to_numpy(zero_copy_only=False)
    return flat.reshape(len(table), N_POINTS, 3)
