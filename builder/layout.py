"""Which files a dataset folder holds, checked against its ``dataset_info.json``.

A build owns its dataset folder (``OUT/assembly2d/<tag>/``). Before MANIFEST is
written, every file that neither a completed unit nor the final step wrote is
removed (:func:`remove_strays`): a file added by hand, a shard of a build of
another config, files of a unit that failed. MANIFEST therefore lists exactly
the files of this build, and a rebuild over a tampered folder ends with the
clean build's MANIFEST. :func:`check_counts` is what ``verify`` adds to the
hashes: the point-cloud shards are exactly those of the furniture
``dataset_info.json`` lists (a ``train-00000-of-00002`` beside ``-of-00006``
shards is reported even when MANIFEST lists it), and rows, drawings, sequences
and tables are as many as it says.
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow.parquet as pq

from builder import schema

#: Files the final single-process step writes (the units write the rest).
FINAL_FILES = (
    *(schema.table_path(name, split) for name in schema.TABLES for split in schema.SPLITS),
    "dataset_info.json",
    "README.md",
    "croissant.json",
    "MANIFEST",
)


def shard_name(split: str, index: int, count: int) -> str:
    """The point-cloud shard of the ``index``-th of ``count`` furniture of ``split`` (by id)."""
    return f"pointclouds/{split}-{index:05d}-of-{count:05d}.parquet"


def remove_strays(root: Path, keep: set[str], skip: str) -> list[str]:
    """Delete files under ``root`` not in ``keep`` (relative POSIX paths), and empty folders.

    ``skip`` names a top-level folder left alone (the build's records). Returns
    the removed files' relative paths, sorted.
    """
    removed = []
    for dirpath, dirnames, filenames in os.walk(root, topdown=True):
        here = Path(dirpath)
        if here == root:
            dirnames[:] = [d for d in dirnames if d != skip]
        for name in filenames:
            p = here / name
            rel = p.relative_to(root).as_posix()
            if rel not in keep:
                p.unlink()
                removed.append(rel)
    for dirpath, _, _ in sorted(os.walk(root), key=lambda w: -len(w[0])):
        here = Path(dirpath)
        if here != root and here.relative_to(root).parts[0] != skip and not any(here.iterdir()):
            here.rmdir()
    return sorted(removed)


def _rows(path: Path) -> int | str:

    try:
        return pq.read_metadata(path).num_rows
    except Exception as exc:  # corrupt parquet: a problem to report, not a crash
        return f"unreadable parquet ({exc})"


def check_counts(root: Path, info: dict, present: set[str]) -> list[str]:
    """Problems of ``root``'s files against ``info`` (its dataset_info.json); one line each.

    ``present`` is the set of the dataset's files (relative POSIX paths).
    """
    try:
        planned = info["config"]["furniture"]
        built = {f["furniture_id"]: f for f in info["furniture"]}
        splits = info["splits"]
    except (KeyError, TypeError) as exc:
        return [f"{root / 'dataset_info.json'}: lacks {exc}"]
    problems = []
    expected = {}
    for split in schema.SPLITS:
        ids = sorted(f["id"] for f in planned if f.get("split") == split)
        for i, fid in enumerate(ids):
            if fid in built:
                expected[shard_name(split, i, len(ids))] = fid
    shards = {rel for rel in present if rel.startswith("pointclouds/")}
    for rel in sorted(shards - set(expected)):
        problems.append(
            f"{root / rel}: not a shard of this dataset "
            f"(dataset_info.json lists {len(expected)} shards for its furniture)"
        )
    for rel in sorted(set(expected) - shards):
        problems.append(f"{root / rel}: missing shard of {expected[rel]}")
    for rel in sorted(set(expected) & shards):
        rows, want = _rows(root / rel), built[expected[rel]].get("n_states")
        if rows != want:
            problems.append(f"{root / rel}: {rows} rows, dataset_info.json says {want} states")
    for split, counts in splits.items():
        n = sum(1 for r in present if r.startswith(f"views/{split}/") and r.endswith(".png"))
        if n != counts.get("views"):
            problems.append(
                f"{root / 'views' / split}: {n} drawings, "
                f"dataset_info.json says {counts.get('views')}"
            )
    n = sum(1 for r in present if r.startswith("mcap/") and r.endswith(".mcap"))
    if n != len(built):
        problems.append(f"{root / 'mcap'}: {n} sequences, dataset_info.json lists {len(built)}")
    for fid in sorted(built):
        for rel in (f"usd/{fid}/parts.usda", f"usd/{fid}/states.usda"):
            if rel not in present:
                problems.append(f"{root / rel}: missing (dataset_info.json lists {fid})")
    want = {
        "furniture": len(built),
        "states": sum(int(s.get("states", 0)) for s in splits.values()),
        "views": sum(int(s.get("views", 0)) for s in splits.values()),
        "pairs": sum(int(s.get("pairs", 0)) for s in splits.values()),
    }
    for name, n in want.items():
        rel = f"tables/{name}.parquet"
        if rel in present:
            rows = _rows(root / rel)
            if rows != n:
                problems.append(f"{root / rel}: {rows} rows, dataset_info.json says {n}")
    return problems
