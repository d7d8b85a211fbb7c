"""Layout and table schemas of a built dataset: the contract between builder and benchmark.

A version lands in ``OUT/assembly2d/<version>/``::

    dataset_info.json          version, release notes, config, counts, hashes, fingerprint
    MANIFEST                   "<sha256>  <relative path>" per file, sorted by path
    README.md                  dataset card (Hugging Face YAML front matter + datasheet)
    croissant.json             MLCommons Croissant metadata
    tables/furniture/<split>.parquet   FURNITURE, one file per split (train, validation, test)
    tables/states/<split>.parquet      STATES
    tables/views/<split>.parquet       VIEWS
    tables/pairs/<split>.parquet       PAIRS (the benchmark pairs of the split)
    pointclouds/<split>-<iiiii>-of-<nnnnn>.parquet   POINTCLOUDS, one row per state
    usd/<furniture>/parts.usda      one Mesh prim per part
    usd/<furniture>/states.usda     a ``state`` variant set: one variant per state
    views/<split>/<class>/<furniture>/<azimuth:03d>.png   torchvision ImageFolder tree
    mcap/<furniture>.mcap           the correct assembly order, step by step

Every state's point cloud is in the normalized frame of its *complete* furniture
(:attr:`builder.furniture.Furniture.normalization`).

Versions 1.0.0 and 2.0.0 named the validation split ``val`` and kept each table in one
file (``tables/<name>.parquet``); :func:`read_table` reads both layouts and gives
split names of today.
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from builder.errors import DatasetError, UnknownNameError

NAME = "assembly2d"
#: Where the dataset is published (Croissant's ``url``; the Hugging Face Hub repository
#: that ``python -m builder export-hf`` output is meant for).
HOMEPAGE = "https://huggingface.co/datasets/assembly2d/assembly2d"
N_POINTS = 2048
SPLITS = ("train", "validation", "test")  # Hugging Face's split names
#: Older split names, still accepted as input (versions 1.0.0 and 2.0.0 wrote "val").
SPLIT_ALIASES = {"val": "validation"}
KINDS = ("complete", "incomplete", "misassembled")
ERROR_FAMILIES = ("wrong_angle", "wrong_site", "wrong_face", "wrong_end")
#: Negative kinds in the pairs table; "positive" marks label-1 pairs.
PAIR_KINDS = ("positive", "incomplete", "misassembled", "other_furniture")

FURNITURE = pa.schema(
    [
        ("furniture_id", pa.string()),
        ("class", pa.string()),
        ("family", pa.string()),
        ("split", pa.string()),
        ("n_parts", pa.int32()),
        ("n_sites", pa.int32()),
        ("n_states", pa.int32()),
        ("source", pa.string()),
        ("license", pa.string()),
    ]
)

STATES = pa.schema(
    [
        ("state_id", pa.string()),
        ("furniture_id", pa.string()),
        ("class", pa.string()),
        ("split", pa.string()),
        ("label", pa.int8()),  # 1 iff complete and correct
        ("kind", pa.string()),  # KINDS
        ("n_placed", pa.int32()),
        ("n_parts", pa.int32()),
        ("placed", pa.list_(pa.int32())),  # part indices
        ("wrong", pa.list_(pa.int32())),  # placed parts not where they belong
        ("n_wrong", pa.int32()),
        ("error_families", pa.list_(pa.string())),  # subset of ERROR_FAMILIES
        ("usd_path", pa.string()),  # relative to the dataset root
        ("usd_prim", pa.string()),  # the state's variant: /<furniture>{state=<variant>}
        ("pointcloud_path", pa.string()),  # shard, relative to the dataset root
        ("pointcloud_row", pa.int64()),
    ]
)

POINTCLOUDS = pa.schema(
    [
        ("state_id", pa.string()),
        ("furniture_id", pa.string()),
        ("label", pa.int8()),
        ("points", pa.list_(pa.list_(pa.float32(), 3), N_POINTS)),
        ("normals", pa.list_(pa.list_(pa.float32(), 3), N_POINTS)),
    ]
)

VIEWS = pa.schema(
    [
        ("view_id", pa.string()),
        ("furniture_id", pa.string()),
        ("class", pa.string()),
        ("split", pa.string()),
        ("azimuth", pa.int16()),  # degrees from +x towards +y
        ("path", pa.string()),  # relative to the dataset root
    ]
)

PAIRS = pa.schema(
    [
        ("pair_id", pa.string()),
        ("split", pa.string()),
        ("furniture_id", pa.string()),  # the furniture drawn
        ("class", pa.string()),
        ("view_id", pa.string()),
        ("state_id", pa.string()),  # the point cloud shown
        ("state_furniture_id", pa.string()),
        ("label", pa.int8()),
        ("negative_kind", pa.string()),  # PAIR_KINDS
        ("hard", pa.bool_()),  # member of the hard tier
        # difficulty of a negative (null for positives; builder.difficulty): the
        # negative state's own drawing at the pair's azimuth vs the positive's
        ("outline_iou", pa.float32()),  # IoU of the filled outer contours
        ("line_f1", pa.float32()),  # F1 of line pixels matched within 2 px
        ("chamfer", pa.float32()),  # cloud vs complete cloud, / complete bbox diagonal
        ("subtle", pa.bool_()),  # outline_iou >= 0.95 (VersionConfig.tiers), line_f1 <= 0.9
        ("ambiguous", pa.bool_()),  # ambiguous tier: line_f1 >= 0.98
        ("mined", pa.bool_()),  # a negative mined for the subtle tier (beyond the quota)
    ]
)

TABLES = {"furniture": FURNITURE, "states": STATES, "views": VIEWS, "pairs": PAIRS}
#: Columns of a table that datasets built before they existed lack (1.0.0, 2.0.0), with
#: the value a reader fills in: no difficulty measured, in no difficulty tier.
ADDED_COLUMNS = {
    "pairs": {"outline_iou": None, "line_f1": None, "chamfer": None, "subtle": False,
              "ambiguous": False, "mined": False},
}


def split_name(name: str) -> str:
    """The split called ``name`` (``val`` is ``validation``).

    Raises
    ------
    UnknownNameError
        Not a split.
    """
    name = SPLIT_ALIASES.get(name, name)
    if name not in SPLITS:

        raise UnknownNameError("split", name, SPLITS)
    return name


def split_seed_key(split: str) -> str:
    """The name a split's random streams are keyed by: ``val`` for validation.

    Keeps the draws of 1.0.0, so renaming the split changed no record.
    """
    return {v: k for k, v in SPLIT_ALIASES.items()}.get(split, split)


def table_path(name: str, split: str) -> str:
    """Relative path of one split's file of index table ``name``."""
    return f"tables/{name}/{split}.parquet"


def table_paths(root: str | os.PathLike, name: str) -> list[Path]:
    """The files of index table ``name`` in a built dataset, in split order.

    A 1.0.0 / 2.0.0 build has one file, ``tables/<name>.parquet``; later builds one per
    split. Missing files are left out (the caller says what is missing).
    """
    root = Path(root)
    per_split = [root / table_path(name, s) for s in SPLITS]
    if any(p.is_file() for p in per_split):
        return [p for p in per_split if p.is_file()]
    single = root / "tables" / f"{name}.parquet"
    return [single] if single.is_file() else []


def read_table(root: str | os.PathLike, name: str) -> pa.Table:
    """Index table ``name`` of a built dataset, all splits, split names of today.

    Raises
    ------
    DatasetError
        The table is missing or unreadable.
    """

    paths = table_paths(root, name)
    if not paths:
        raise DatasetError(f"{Path(root) / 'tables' / name}: missing table")
    try:
        parts = [pq.read_table(p) for p in paths]
    except (OSError, pa.ArrowException) as exc:
        raise DatasetError(f"{paths[0]}: unreadable ({exc})") from None
    table = pa.concat_tables(parts, promote_options="default") if len(parts) > 1 else parts[0]
    older = paths[0].parent.name == "tables"  # one file per table: a 1.0.0 / 2.0.0 build
    if older and "split" in table.column_names:
        col = table["split"].to_pylist()
        i = table.column_names.index("split")
        renamed = [SPLIT_ALIASES.get(v, v) for v in col]
        table = table.set_column(i, table.schema.field(i), pa.array(renamed, pa.string()))
    return table
