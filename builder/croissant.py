"""MLCommons Croissant 1.1 metadata (``croissant.json``) of a built dataset.

Each index table is a ``cr:FileObject`` with its sha256, the point-cloud shards a
``cr:FileSet``, and each table a ``cr:RecordSet`` whose fields (names, types, list
columns as ``isArray`` with their ``arrayShape``, e.g. ``2048,3`` for points) come
from the pyarrow schemas of :mod:`builder.schema`, so the metadata cannot drift from
the files. The Responsible-AI fields (``rai:dataCollection``, ``rai:dataBiases``...)
are the dataset card's Datasheets passages marked for them
(:func:`builder.card.datasheet_fields`). The output is deterministic: sorted keys,
files in path order, no date but the version's frozen release date.
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Mapping
from pathlib import Path

import pyarrow as pa

from builder import card, schema
from builder.card import datasheet_fields
from builder.errors import DatasetError
from builder.store import atomic_write_text

CONFORMS_TO = "http://mlcommons.org/croissant/1.1"
PARQUET = "application/x-parquet"
#: SPDX ids to license URLs (Croissant wants a URL or a CreativeWork).
LICENSE_URLS = {"mit": "https://opensource.org/licenses/MIT"}
#: Who made the dataset (``dataset_info["creator"]`` overrides).
CREATOR = {"@type": "sc:Organization", "name": "The assembly2d authors"}

CONTEXT = {
    "@language": "en",
    "@vocab": "https://schema.org/",
    "arrayShape": "cr:arrayShape",
    "citeAs": "cr:citeAs",
    "column": "cr:column",
    "conformsTo": "dct:conformsTo",
    "containedIn": "cr:containedIn",
    "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/",
    "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
    "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"},
    "extract": "cr:extract",
    "field": "cr:field",
    "fileProperty": "cr:fileProperty",
    "fileObject": "cr:fileObject",
    "fileSet": "cr:fileSet",
    "format": "cr:format",
    "includes": "cr:includes",
    "isArray": "cr:isArray",
    "isLiveDataset": "cr:isLiveDataset",
    "jsonPath": "cr:jsonPath",
    "key": "cr:key",
    "md5": "cr:md5",
    "parentField": "cr:parentField",
    "path": "cr:path",
    "recordSet": "cr:recordSet",
    "references": "cr:references",
    "regex": "cr:regex",
    "repeated": "cr:repeated",
    "replace": "cr:replace",
    "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/",
    "separator": "cr:separator",
    "source": "cr:source",
    "subField": "cr:subField",
    "transform": "cr:transform",
}

#: Record set -> (schema, key column, description)
RECORD_SETS = {
    "furniture": (schema.FURNITURE, "furniture_id", "One row per furniture: class, split, source."),
    "states": (
        schema.STATES,
        "state_id",
        "One row per assembly state: label, kind, placed and wrong parts, error families, "
        "where its USD prim and point cloud are.",
    ),
    "views": (schema.VIEWS, "view_id", "One row per manual-like view (PNG)."),
    "pairs": (
        schema.PAIRS,
        "pair_id",
        "Benchmark pairs (view, state) per split, with label, negative kind, hard tier, "
        "difficulty (outline_iou, line_f1, chamfer) and the subtle and ambiguous tiers.",
    ),
}


def _data_type(t: pa.DataType) -> tuple[str, tuple[int, ...]]:
    """Croissant data type of an arrow type and its array shape (``()``: a scalar).

    Nested lists give one dimension each: their fixed size, or -1 when it varies.
    """
    if pa.types.is_list(t) or pa.types.is_fixed_size_list(t) or pa.types.is_large_list(t):
        dtype, inner = _data_type(t.value_type)
        size = t.list_size if pa.types.is_fixed_size_list(t) else -1
        return dtype, (size, *inner)
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        return "sc:Text", ()
    if pa.types.is_boolean(t):
        return "sc:Boolean", ()
    if pa.types.is_integer(t):
        return "sc:Integer", ()
    if pa.types.is_floating(t):
        return "sc:Float", ()
    raise DatasetError(f"no Croissant data type for arrow type {t}")


def _fields(record_set: str, table_schema: pa.Schema, source: dict) -> list[dict]:
    out = []
    for f in table_schema:
        dtype, shape = _data_type(f.type)
        field = {
            "@type": "cr:Field",
            "@id": f"{record_set}/{f.name}",
            "name": f.name,
            "description": f"{f.name} ({f.type})",
            "dataType": dtype,
            "source": dict(source, extract={"column": f.name}),
        }
        if shape:
            field["isArray"] = True
            field["arrayShape"] = ",".join(str(n) for n in shape)
        out.append(field)
    return out


def croissant_json(
    dataset_info: Mapping, files: Mapping[str, str], card_text: str | None = None
) -> dict:
    """Croissant 1.1 JSON-LD of a dataset.

    Parameters
    ----------
    dataset_info : mapping
        ``name``, ``version``, ``release_date``, ``license``, optional ``description``,
        ``url``, ``citation``, ``sources`` (as for the dataset card).
    files : mapping of str to str
        Relative path -> sha256 (the MANIFEST). ``tables/<name>/<split>.parquet``
        become FileObjects, each table a FileSet and a record set;
        ``pointclouds/*.parquet`` a FileSet.
    card_text : str, optional
        The rendered dataset card (default: rendered from ``dataset_info``); its
        marked Datasheets passages fill the ``rai:`` fields.

    Raises
    ------
    DatasetError
        A required ``dataset_info`` key is missing.
    """
    missing = [k for k in ("name", "version", "release_date", "license") if k not in dataset_info]
    if missing:
        raise DatasetError(f"dataset_info lacks {', '.join(missing)} (needed by croissant.json)")
    name = str(dataset_info["name"])
    license_id = str(dataset_info["license"])
    distribution: list[dict] = []
    record_sets: list[dict] = []
    for table, (table_schema, key, description) in RECORD_SETS.items():
        paths = [schema.table_path(table, s) for s in schema.SPLITS]
        paths = [p for p in paths if p in files]
        if not paths:
            continue
        for path in paths:  # each split's file with its hash
            distribution.append(
                {
                    "@type": "cr:FileObject",
                    "@id": path,
                    "name": path,
                    "contentUrl": path,
                    "encodingFormat": PARQUET,
                    "sha256": files[path],
                }
            )
        # the records of every split: a FileSet over the table's folder
        distribution.append(
            {
                "@type": "cr:FileSet",
                "@id": f"{table}-files",
                "name": f"{table}-files",
                "description": f"The {table} table, one Parquet file per split.",
                "encodingFormat": PARQUET,
                "includes": f"tables/{table}/*.parquet",
            }
        )
        record_sets.append(
            {
                "@type": "cr:RecordSet",
                "@id": table,
                "name": table,
                "description": description,
                "key": {"@id": f"{table}/{key}"},
                "field": _fields(table, table_schema, {"fileSet": {"@id": f"{table}-files"}}),
            }
        )
    if any(p.startswith("pointclouds/") and p.endswith(".parquet") for p in files):
        distribution.append(
            {
                "@type": "cr:FileSet",
                "@id": "pointcloud-shards",
                "name": "pointcloud-shards",
                "description": "Point-cloud shards, one row per state (fixed-size lists).",
                "encodingFormat": PARQUET,
                "includes": "pointclouds/*.parquet",
            }
        )
        record_sets.append(
            {
                "@type": "cr:RecordSet",
                "@id": "pointclouds",
                "name": "pointclouds",
                "description": (
                    f"{schema.N_POINTS} points and unit normals per state, float32, in the "
                    "normalized frame of the complete furniture (points and normals are "
                    f"({schema.N_POINTS}, 3) lists)."
                ),
                "key": {"@id": "pointclouds/state_id"},
                "field": _fields(
                    "pointclouds", schema.POINTCLOUDS, {"fileSet": {"@id": "pointcloud-shards"}}
                ),
            }
        )
    description = dataset_info.get(
        "description",
        "Furniture assembly states (OpenUSD, point clouds with normals), manual-like drawings "
        "and benchmark pairs for learning assembly from 2D instructions.",
    )
    out = {
        "@context": CONTEXT,
        "@type": "sc:Dataset",
        "conformsTo": CONFORMS_TO,
        "name": name,
        "description": description,
        "version": str(dataset_info["version"]),
        "datePublished": str(dataset_info["release_date"]),
        "license": LICENSE_URLS.get(license_id.lower(), license_id),
        "keywords": ["furniture assembly", "point clouds", "OpenUSD", "2D-3D conformity"],
        # web addresses only: a generator in this repository is named in the card instead
        "isBasedOn": [
            s["url"]
            for s in dataset_info.get("sources", ())
            if str(s.get("url", "")).startswith(("https://", "http://"))
        ],
        "creator": dataset_info.get("creator") or CREATOR,
        "url": dataset_info.get("url") or schema.HOMEPAGE,
        "distribution": distribution,
        "recordSet": record_sets,
    }
    out["citeAs"] = dataset_info.get("citation") or _citation(dataset_info)
    if card_text is None:

        card_text = card.render(dict(dataset_info))

    for key, text in sorted(datasheet_fields(card_text).items()):
        out[f"rai:{key}"] = text
    # a deep copy: consumers (mlcroissant among them) may mutate the document, and it
    # must not share dicts with module constants such as CONTEXT
    return copy.deepcopy(out)


def _citation(info: Mapping) -> str:
    """A BibTeX ``@misc`` entry for the dataset version (when none is given)."""
    year = str(info["release_date"])[:4]
    key = f"{info['name']}_{str(info['version']).replace('.', '_')}"
    return (
        f"@misc{{{key}, title = {{{info['name']}: furniture assembly states and manual-like "
        f"drawings}}, note = {{version {info['version']}}}, year = {{{year}}}}}"
    )


def dumps(doc: Mapping) -> str:
    """Deterministic JSON text: sorted keys, two-space indent, final newline."""
    return json.dumps(doc, sort_keys=True, indent=2, ensure_ascii=False) + "\n"


def write_croissant(
    dataset_info: Mapping,
    files: Mapping[str, str],
    path: str | os.PathLike,
    card_text: str | None = None,
) -> Path:
    """Write ``croissant.json`` atomically."""
    return atomic_write_text(path, dumps(croissant_json(dataset_info, files, card_text)))
