"""Fixtures for the output-writer tests: hand-built furniture and states."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from builder.furniture import Furniture, Part
from builder.geometry import pose
from builder.states import AssemblyState

SHARED_ASSETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets" / "ikea-furniture"


def box_part(index: int, extents, target) -> Part:
    mesh = trimesh.creation.box(extents=extents)
    return Part(
        index, f"{index}_box", np.asarray(mesh.vertices, float), np.asarray(mesh.faces), target
    )


def make_boxes() -> Furniture:
    """A two-part 'table': a 1 x 1 x 0.1 top on a 0.1 x 0.1 x 1 leg (top area ~3x the leg's)."""
    top = box_part(0, (1.0, 1.0, 0.1), pose((0.0, 0.0, 1.05)))
    leg = box_part(1, (0.1, 0.1, 1.0), pose((0.0, 0.0, 0.5)))
    return Furniture(
        id="table_boxes_0001",
        family="boxes",
        cls="table",
        parts=[top, leg],
        sites=[],
        welds=((0, 1),),
        seed=0,
        source="boxes.xml",
        license="MIT",
    )


@pytest.fixture
def boxes() -> Furniture:
    return make_boxes()


def complete(f: Furniture) -> AssemblyState:
    return AssemblyState(
        furniture=f.id,
        placed=tuple(range(f.n_parts)),
        poses=np.stack([p.target for p in f.parts]),
        kind="complete",
        key="complete",
    )


def incomplete(f: Furniture, drop: int) -> AssemblyState:
    keep = tuple(i for i in range(f.n_parts) if i != drop)
    return AssemblyState(
        furniture=f.id,
        placed=keep,
        poses=np.stack([f.parts[i].target for i in keep]),
        kind="incomplete",
        key=f"without-{drop}",
    )


def misassembled(f: Furniture, part: int, moved: np.ndarray, family="wrong_end") -> AssemblyState:
    poses = np.stack([p.target for p in f.parts])
    poses[part] = moved
    return AssemblyState(
        furniture=f.id,
        placed=tuple(range(f.n_parts)),
        poses=poses,
        kind="misassembled",
        wrong=(part,),
        errors=(family,),
        key=f"moved-{part}",
    )


@pytest.fixture
def ikea():
    """Loader of a real IKEA-env furniture; skips when the assets are absent."""
    from builder import assets, ikea

    root = os.environ.get("ASSEMBLY2D_ASSETS") or str(SHARED_ASSETS)
    if not Path(root, "table_lack_0825.xml").is_file():
        pytest.skip(f"IKEA furniture assets not found (set ASSEMBLY2D_ASSETS; looked in {root})")

    def load(fid: str) -> Furniture:
        return ikea.load(assets.xml_path(fid, root), fid)

    return load


def dataset_info() -> dict:
    """A small but complete ``dataset_info`` as the pipeline writes it."""
    furniture = [
        {
            "furniture_id": "table_boxes_0001",
            "class": "table",
            "split": "train",
            "n_parts": 2,
            "n_states": 3,
        },
        {
            "furniture_id": "table_boxes_0002",
            "class": "table",
            "split": "test",
            "n_parts": 2,
            "n_states": 2,
        },
    ]
    return {
        "name": "assembly2d",
        "version": "1.0.0",
        "release_date": "2025-06-01",
        "release_notes": "First release: the thesis dataset.",
        "license": "mit",
        "config": {"n_points": 2048, "cap": 1000, "seed": 1},
        "splits": {
            "train": {"furniture": 1, "states": 3, "views": 0, "pairs": 4},
            "test": {"furniture": 1, "states": 2, "views": 0, "pairs": 2},
        },
        "counts": {
            "kind": {"complete": 2, "incomplete": 2, "misassembled": 1},
            "error_family": {"wrong_end": 1},
        },
        "furniture": furniture,
        "sources": [
            {
                "name": "IKEA Furniture Assembly Environment",
                "license": "MIT",
                "url": "https://github.com/clvrai/furniture",
                "commit": "ed4a905",
            },
        ],
        "notes": ["Splits follow the thesis' Table 4.2 where its Table 4.4 disagrees."],
        "fingerprint": "abc123",
        "code_version": "0.1.0",
        "has_views": False,
    }


def write_mini_dataset(root: Path, f: Furniture) -> dict[str, str]:
    """Tables, point-cloud shards and a card for ``f``'s few states; returns path -> sha256."""
    import hashlib

    import pyarrow as pa
    import pyarrow.parquet as pq

    from builder import pointcloud, schema
    from builder.geometry import rng_for

    moved = pose((0.3, 0.0, 0.5), (np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0))
    by_split = {
        "train": [complete(f), incomplete(f, 1), misassembled(f, 1, moved)],
        "test": [incomplete(f, 0)],
    }
    state_rows, pair_rows = [], []
    for split, states in by_split.items():
        shard = f"pointclouds/{split}-00000-of-00001.parquet"
        rows = []
        for row, s in enumerate(states):
            p, n = pointcloud.sample_state(f, s, rng=rng_for(1, s.id, "points"))
            rows.append(
                {
                    "state_id": s.id,
                    "furniture_id": f.id,
                    "label": s.label,
                    "points": p,
                    "normals": n,
                }
            )
            state_rows.append(
                {
                    "state_id": s.id,
                    "furniture_id": f.id,
                    "class": f.cls,
                    "split": split,
                    "label": s.label,
                    "kind": s.kind,
                    "n_placed": s.n_placed,
                    "n_parts": f.n_parts,
                    "placed": list(s.placed),
                    "wrong": list(s.wrong),
                    "n_wrong": len(s.wrong),
                    "error_families": list(s.errors),
                    "usd_path": f"usd/{f.id}/states.usda",
                    "usd_prim": f"/{f.id}/x",
                    "pointcloud_path": shard,
                    "pointcloud_row": row,
                }
            )
            pair_rows.append(
                {
                    "pair_id": f"{split}-{row}",
                    "split": split,
                    "furniture_id": f.id,
                    "class": f.cls,
                    "view_id": "",
                    "state_id": s.id,
                    "state_furniture_id": f.id,
                    "label": s.label,
                    "negative_kind": "positive" if s.label else s.kind,
                    "hard": False,
                    "outline_iou": None,
                    "line_f1": None,
                    "chamfer": None,
                    "subtle": False,
                    "ambiguous": False,
                    "mined": False,
                }
            )
        pointcloud.write_shard(root / shard, rows)
    furniture_rows = [
        {
            "furniture_id": f.id,
            "class": f.cls,
            "family": f.family,
            "split": "train",
            "n_parts": f.n_parts,
            "n_sites": 0,
            "n_states": len(state_rows),
            "source": f.source,
            "license": f.license,
        }
    ]
    for name, rows in (("states", state_rows), ("pairs", pair_rows), ("furniture", furniture_rows)):
        for split in schema.SPLITS:  # one file per split, as the pipeline writes them
            path = root / schema.table_path(name, split)
            path.parent.mkdir(parents=True, exist_ok=True)
            part = [r for r in rows if r["split"] == split]
            pq.write_table(pa.Table.from_pylist(part, schema=schema.TABLES[name]), path)
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*.parquet"))
    }
