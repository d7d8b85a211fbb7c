"""Layout and table schemas of a built dataset: the contract between builder and benchmark.

A version lands in ``OUT/assembly2d/<version>/``::

    dataset_info.json          version, release notes, config, counts, hashes, fingerprint
    MANIFEST                   "<sha256>  <relative path>" per file, sorted by path
    README.md                  dataset card (Hugging Face YAML front matter + datasheet)
    croissant.json             MLCommons Croissant metadata
    tables/furniture.parquet   FURNITURE
    tables/states.parquet      STATES
    tables/views.parquet       VIEWS
    tables/pairs.parquet       PAIRS (benchmark pairs for every split)
    pointclouds/<split>-<iiiii>-of-<nnnnn>.parquet   POINTCLOUDS, one row per state
    usd/<furniture>/parts.usda      one Mesh prim per part
    usd/<furniture>/states.usda     a ``state`` variant set: one variant per state
    views/<split>/<class>/<furniture>/<azimuth:03d>.png   torchvision ImageFolder tree
    mcap/<furniture>.mcap           the correct assembly order, step by step

Every state's point cloud is in the normalized frame of its *complete* furniture
(:attr:`builder.furniture.Furniture.normalization`).
"""

from __future__ import annotations

import pyarrow as pa

NAME = "assembly2d"
N_POINTS = 2048
SPLITS = ("train", "val", "test")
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
    ]
)

TABLES = {"furniture": FURNITURE, "states": STATES, "views": VIEWS, "pairs": PAIRS}
