"""``python -m builder export-hf DIR --out HFDIR``: a self-contained Hugging Face folder.

The built dataset keeps drawings as PNG files and point clouds in shards, referenced by
id from the index tables. The export joins them per benchmark pair into rows that
``datasets.load_dataset(HFDIR)`` loads as they are, with typed features:

- ``image``: the drawing, PNG bytes embedded (``datasets.Image``);
- ``points``, ``normals``: ``(2048, 3) float32`` (fixed-length ``datasets.List``);
- ``label`` (``ClassLabel``: ``nonconforming`` / ``conforming``), ``negative_kind``
  (``ClassLabel`` over :data:`builder.schema.PAIR_KINDS`), ``hard`` (bool);
- ids: ``pair_id``, ``furniture_id``, ``class``, ``view_id``, ``state_id``,
  ``state_furniture_id``.

Layout: ``README.md`` (card with ``configs``: train / validation / test) and
``data/<split>-<iiiii>-of-<nnnnn>.parquet``; the features travel in each file's
Hugging Face schema metadata. The folder is written beside ``--out`` and renamed
into place when complete; the same dataset gives the same bytes.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from rich.console import Console
from rich.progress import Progress

from builder import card, schema
from builder.errors import ConfigError, DatasetError, MissingDependencyError
from builder.reader import DatasetReader

ROWS_PER_SHARD = 4096
ROW_GROUP = 256
LABEL_NAMES = ("nonconforming", "conforming")  # label 0 / 1


def features():
    """The ``datasets.Features`` of an exported row."""
    try:
        # lazy: optional dependency: a missing one gets a clear message
        import datasets
    except ImportError:
        raise MissingDependencyError("datasets", "hf") from None
    cloud = datasets.List(
        datasets.List(datasets.Value("float32"), length=3), length=schema.N_POINTS
    )
    return datasets.Features(
        {
            "pair_id": datasets.Value("string"),
            "image": datasets.Image(),
            "points": cloud,
            "normals": cloud,
            "label": datasets.ClassLabel(names=list(LABEL_NAMES)),
            "negative_kind": datasets.ClassLabel(names=list(schema.PAIR_KINDS)),
            "hard": datasets.Value("bool"),
            "furniture_id": datasets.Value("string"),
            "class": datasets.Value("string"),
            "view_id": datasets.Value("string"),
            "state_id": datasets.Value("string"),
            "state_furniture_id": datasets.Value("string"),
        }
    )


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"--out {out} exists and is not an empty folder; choose a new one")


def _card(info: dict, splits: dict[str, list[str]], counts: dict[str, int]) -> str:

    front = {
        "license": info.get("license", "mit"),
        "pretty_name": f"{info.get('name', schema.NAME)} {info.get('version', '')} pairs".strip(),
        "task_categories": list(card.TASK_CATEGORIES),
        "tags": sorted(card.TAGS),
        "size_categories": [card.size_category(sum(counts.values()))],
        "configs": [
            {
                "config_name": "default",
                "default": True,
                "data_files": [
                    {"split": s, "path": f"data/{s}-*.parquet"}
                    for s in schema.SPLITS
                    if s in splits
                ],
            }
        ],
    }
    rows = "\n".join(f"| {s} | {counts[s]} |" for s in schema.SPLITS if s in splits)
    return (
        f"---\n{card.to_yaml(front)}---\n\n"
        f"# {info.get('name', schema.NAME)} {info.get('version', '')}: benchmark pairs\n\n"
        "Each row is one benchmark pair of the conformity task: a manual-like drawing "
        "(`image`) and an assembly state's point cloud (`points`, `normals`, (2048, 3) "
        "float32); `label` is 1 (`conforming`) iff the cloud is the complete, correct "
        "assembly of the furniture drawn; `negative_kind` says what a negative is; `hard` "
        "marks the hard tier.\n\n"
        "| split | pairs |\n|---|---|\n"
        f"{rows}\n\n"
        "```python\nfrom datasets import load_dataset\n"
        'ds = load_dataset("PATH/TO/THIS/FOLDER")  # train / validation / test\n```\n\n'
        f"Exported by `python -m builder export-hf` from {info.get('name', schema.NAME)} "
        f"{info.get('version', '')} (fingerprint `{info.get('fingerprint', 'n/a')}`); "
        "the full dataset card, USD states, MCAP sequences and Croissant metadata are in "
        "that build.\n"
    )


def _cloud_array(arrays) -> pa.Array:
    """``(b, 2048, 3)`` float32 as the fixed-size list column of :func:`features`."""

    flat = pa.array(np.ascontiguousarray(np.stack(arrays), dtype=np.float32).ravel())
    return pa.FixedSizeListArray.from_arrays(
        pa.FixedSizeListArray.from_arrays(flat, 3), schema.N_POINTS
    )


def _batch(batch, data: Path, view_path: dict, images: dict, reader, arrow_schema) -> pa.Table:
    """One row group: the pairs of ``batch`` (a DataFrame indexed by pair id) joined."""
    kind_index = {k: i for i, k in enumerate(schema.PAIR_KINDS)}
    for v in batch.view_id:
        if v not in images:  # each drawing read once, embedded as its PNG bytes
            png = data / view_path[v]
            if not png.is_file():
                raise DatasetError(f"{png}: missing drawing")
            images[v] = png.read_bytes()
    # the states' clouds, each shard read once per batch; not cached (one pass)
    pts, nrm = reader.clouds(list(batch.state_id), normals=True, cache=False)
    got = list(zip(pts, nrm, strict=True))
    columns = {
        "pair_id": list(batch.index),
        "image": [{"bytes": images[v], "path": None} for v in batch.view_id],
        "points": _cloud_array([g[0] for g in got]),
        "normals": _cloud_array([g[1] for g in got]),
        "label": [int(x) for x in batch.label],
        "negative_kind": [kind_index[k] for k in batch.negative_kind],
        "hard": [bool(x) for x in batch.hard],
        "furniture_id": list(batch.furniture_id),
        "class": list(batch["class"]),
        "view_id": list(batch.view_id),
        "state_id": list(batch.state_id),
        "state_furniture_id": list(batch.state_furniture_id),
    }
    return pa.Table.from_pydict(columns, schema=arrow_schema)


def export(data: str | os.PathLike, out: str | os.PathLike, progress: bool = True) -> Path:
    """Write the pairs of the dataset ``data`` as a Hugging Face folder ``out``.

    Raises
    ------
    DatasetError
        ``data`` is not a built dataset, or a drawing is missing.
    ConfigError
        ``out`` exists and is not empty.
    """

    data, out = Path(data), Path(out)
    info_path = data / "dataset_info.json"
    if not info_path.is_file():
        raise DatasetError(f"{data}: not a built dataset (no dataset_info.json)")
    _check_out(out)
    info = json.loads(info_path.read_text())
    feats = features()
    arrow_schema = feats.arrow_schema
    reader = DatasetReader(data)
    pairs, views = reader.pairs, reader.views
    view_path = dict(zip(views.view_id, views.path, strict=True))
    splits = {s: sorted(pairs.pair_id[pairs.split == s]) for s in schema.SPLITS}
    splits = {s: ids for s, ids in splits.items() if ids}
    by_id = pairs.set_index("pair_id")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    images: dict[str, bytes] = {}
    try:
        (tmp / "data").mkdir()
        with Progress(console=Console(stderr=True), disable=not progress) as bar:
            task = bar.add_task("exporting pairs", total=len(pairs))
            for split, ids in splits.items():
                n_shards = max(1, -(-len(ids) // ROWS_PER_SHARD))
                for k in range(n_shards):
                    chunk = ids[k * ROWS_PER_SHARD : (k + 1) * ROWS_PER_SHARD]
                    path = tmp / "data" / f"{split}-{k:05d}-of-{n_shards:05d}.parquet"
                    with pq.ParquetWriter(path, arrow_schema, compression="zstd") as writer:
                        for j in range(0, len(chunk), ROW_GROUP):
                            batch = by_id.loc[chunk[j : j + ROW_GROUP]]
                            table = _batch(batch, data, view_path, images, reader, arrow_schema)
                            writer.write_table(table, row_group_size=ROW_GROUP)
                            bar.advance(task, len(batch))
        counts = {s: len(ids) for s, ids in splits.items()}
        (tmp / "README.md").write_text(_card(info, splits, counts), encoding="utf-8")
        if out.exists():
            out.rmdir()  # empty, checked above
        os.chmod(tmp, 0o755)  # mkdtemp makes it private
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out
