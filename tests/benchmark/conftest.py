"""A synthetic dataset in the builder's exact layout (:mod:`builder.schema`), so the
benchmark is tested without a real build.

Furniture are unions of boxes (tables, chairs, bookcases with jittered dimensions),
normalized like the builder's (bounding-box centre at the origin, longest side 0.5 m).
States: the complete one, incomplete ones (a connected subset of the parts, correctly
placed: smaller and emptier clouds) and misassembled ones (some parts shifted or
turned; some with every part placed, which feed the hard tier). Drawings are the
boxes' edges projected by :class:`builder.camera.Camera` and drawn with cv2. The pairs
table follows the builder's contract: per split and drawn furniture, balanced
positives/negatives, negatives of kinds incomplete/misassembled/other_furniture.

Run as a script to write a larger one (timing before a real build exists)::

    PYTHONPATH=. python tests/benchmark/conftest.py OUT_DIR --states 1000
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from builder import schema
from builder.camera import Camera, view_azimuths
from builder.geometry import rng_for

VERSION = "1.0.0"
TINY = {"train": {"bookcase": 2, "chair": 2, "table": 2}, "validation": {"chair": 1},
        "test": {"bookcase": 2, "chair": 2, "table": 2}}
#: The version-1 test split's shape (1 bookcase, 1 chair, 2 tables), for timing.
V1_LIKE = {"train": {"bookcase": 1, "chair": 1, "table": 1}, "validation": {},
           "test": {"bookcase": 1, "chair": 1, "table": 2}}


def _furniture_boxes(cls: str, rng: np.random.Generator) -> np.ndarray:
    """Parts as boxes, ``(p, 2, 3) float64`` (centre, half size), normalized."""
    j = lambda lo, hi: rng.uniform(lo, hi)  # noqa: E731
    boxes = []
    if cls == "table":
        w, d, h, t, leg = j(0.8, 1.2), j(0.5, 0.8), j(0.6, 0.8), j(0.03, 0.06), j(0.04, 0.07)
        boxes.append(((0, 0, h - t / 2), (w / 2, d / 2, t / 2)))
        for sx in (-1, 1):
            for sy in (-1, 1):
                boxes.append(((sx * (w / 2 - leg), sy * (d / 2 - leg), (h - t) / 2),
                              (leg / 2, leg / 2, (h - t) / 2)))
    elif cls == "chair":
        w, d, hs, hb, t, leg = j(0.4, 0.5), j(0.4, 0.5), j(0.4, 0.5), j(0.35, 0.5), 0.04, 0.04
        boxes.append(((0, 0, hs), (w / 2, d / 2, t / 2)))
        for sx in (-1, 1):
            for sy in (-1, 1):
                boxes.append(((sx * (w / 2 - leg), sy * (d / 2 - leg), hs / 2),
                              (leg / 2, leg / 2, hs / 2)))
        boxes.append(((0, -d / 2 + t / 2, hs + hb / 2), (w / 2, t / 2, hb / 2)))
    else:  # bookcase
        w, d, h, t = j(0.6, 0.9), j(0.25, 0.35), j(1.2, 2.0), 0.02
        n_shelves = int(rng.integers(2, 5))
        for sx in (-1, 1):
            boxes.append(((sx * (w / 2 - t / 2), 0, h / 2), (t / 2, d / 2, h / 2)))
        for z in np.linspace(t / 2, h - t / 2, n_shelves + 2):
            boxes.append(((0, 0, z), (w / 2 - t, d / 2, t / 2)))
        boxes.append(((0, -d / 2 + t / 4, h / 2), (w / 2 - t, t / 4, h / 2)))
    b = np.array(boxes, dtype=np.float64)
    lo = (b[:, 0] - b[:, 1]).min(axis=0)
    hi = (b[:, 0] + b[:, 1]).max(axis=0)
    scale = 0.5 / (hi - lo).max()
    b[:, 0] = (b[:, 0] - (lo + hi) / 2) * scale
    b[:, 1] *= scale
    return b


def _states(fid: str, boxes: np.ndarray, n_states: int, rng: np.random.Generator) -> list[dict]:
    """The complete state plus ``n_states - 1`` incomplete/misassembled ones."""
    n = len(boxes)
    out = [{"kind": "complete", "placed": list(range(n)), "wrong": [], "boxes": boxes}]
    seen = set()
    while len(out) < n_states:
        if rng.random() < 0.5:
            k = int(rng.integers(1, n))
            placed = sorted({0, *rng.choice(np.arange(1, n), k - 1, replace=False).tolist()})
            key = ("i", tuple(placed), len(out) // (2 ** n))  # allow repeats of small sets
            b = boxes[placed].copy()
            b[:, 0] += rng.normal(0, 1e-4, b[:, 0].shape)  # distinct clouds for repeats
            state = {"kind": "incomplete", "placed": placed, "wrong": [], "boxes": b}
        else:
            k = n if rng.random() < 0.5 else int(rng.integers(2, n + 1))
            placed = sorted({0, *rng.choice(np.arange(1, n), k - 1, replace=False).tolist()})
            b = boxes[placed].copy()
            n_wrong = int(rng.integers(1, min(3, len(placed)) + 1))
            wrong_pos = rng.choice(np.arange(len(placed)), n_wrong, replace=False)
            for i in wrong_pos:
                if rng.random() < 0.5:
                    b[i, 0] += rng.uniform(-0.12, 0.12, 3)
                else:  # turned 90 degrees: two half sizes swap
                    ax = rng.choice(3, 2, replace=False)
                    b[i, 1, ax] = b[i, 1, ax[::-1]]
            key = ("m", len(out))
            state = {"kind": "misassembled", "placed": placed,
                     "wrong": sorted(placed[i] for i in wrong_pos), "boxes": b}
        if key in seen:
            continue
        seen.add(key)
        out.append(state)
    for i, s in enumerate(out):
        s["state_id"] = f"{fid}-{s['kind'][0]}{len(s['placed']):02d}-{i:05d}"
    return out


def _sample_boxes(boxes: np.ndarray, n: int, rng: np.random.Generator):
    """Area-weighted surface samples of boxes: points, normals ``(n, 3) float32``."""
    c, h = boxes[:, 0], boxes[:, 1]
    # faces: (box, axis, sign); area of the face normal to axis a = 4 * h_b * h_c
    areas = np.stack([4 * h[:, 1] * h[:, 2], 4 * h[:, 0] * h[:, 2], 4 * h[:, 0] * h[:, 1]], 1)
    areas = np.repeat(areas[:, :, None], 2, axis=2).ravel()
    face = rng.choice(len(areas), n, p=areas / areas.sum())
    box, axis, sign = face // 6, (face // 2) % 3, np.where(face % 2 == 0, -1.0, 1.0)
    u = rng.uniform(-1, 1, (n, 3))
    u[np.arange(n), axis] = sign
    pts = c[box] + u * h[box]
    nrm = np.zeros((n, 3))
    nrm[np.arange(n), axis] = sign
    return pts.astype(np.float32), nrm.astype(np.float32)


_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
          (0, 4), (1, 5), (2, 6), (3, 7)]


def _draw(boxes: np.ndarray, azimuth: int) -> np.ndarray:
    cam = Camera(float(azimuth))
    img = np.full((cam.size, cam.size), 255, np.uint8)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for c, h in boxes:
        uv, _ = cam.project(c + signs * h)
        q = np.round(uv * 16).astype(np.int32)  # 4 bits of sub-pixel precision
        for a, b in _EDGES:
            cv2.line(img, tuple(q[a]), tuple(q[b]), 0, 1, cv2.LINE_AA, shift=4)
    return img


def _fixed_list(arr: np.ndarray) -> pa.Array:
    flat = pa.array(arr.reshape(-1).astype(np.float32), pa.float32())
    return pa.FixedSizeListArray.from_arrays(
        pa.FixedSizeListArray.from_arrays(flat, 3), schema.N_POINTS)


def _write_table(df: pd.DataFrame, sch: pa.Schema, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pandas(df, schema=sch, preserve_index=False), path)


def write_synthetic_dataset(
    base: Path,
    *,
    layout: dict | None = None,
    states_per_furniture: int = 30,
    train_azimuth_step: int = 15,
    shard_rows: int = 512,
    other_pairs: int = 8,
    seed: int = 0,
) -> Path:
    """Write a synthetic dataset to ``base/assembly2d/1.0.0/`` and return that folder.

    Parameters
    ----------
    layout : dict
        ``{split: {class: number of furniture}}`` (default :data:`TINY`).
    states_per_furniture : int
        States per furniture, the complete one included.
    train_azimuth_step : int
        Train/val views every this many degrees (test: 0..89, as the protocol).
    other_pairs : int
        Negative pairs per other furniture of the class (its complete cloud, drawn views).
    """
    layout = layout or TINY
    root = Path(base) / schema.NAME / VERSION
    furn_rows, state_rows, view_rows, pair_rows = [], [], [], []
    clouds: dict[str, list] = {s: [] for s in schema.SPLITS}
    boxes_of, states_of = {}, {}
    for split in schema.SPLITS:
        for cls, count in sorted(layout.get(split, {}).items()):
            for k in range(count):
                key = schema.split_seed_key(split)  # "val": the same furniture as before
                fid = f"{cls}_synth{key}{k}_{hash_int(seed, key, cls, k) % 10000:04d}"
                rng = rng_for(seed, "synthetic", fid)
                boxes = _furniture_boxes(cls, rng)
                states = _states(fid, boxes, states_per_furniture, rng)
                boxes_of[fid], states_of[fid] = boxes, states
                furn_rows.append({
                    "furniture_id": fid, "class": cls, "family": fid.split("_")[1],
                    "split": split, "n_parts": len(boxes), "n_sites": 2 * len(boxes),
                    "n_states": len(states), "source": "synthetic", "license": "CC0-1.0"})
                for s in states:
                    pts, nrm = _sample_boxes(s["boxes"], schema.N_POINTS, rng)
                    clouds[split].append((s["state_id"], fid, int(s["kind"] == "complete"),
                                          pts, nrm))
                    state_rows.append({
                        "state_id": s["state_id"], "furniture_id": fid, "class": cls,
                        "split": split, "label": int(s["kind"] == "complete"),
                        "kind": s["kind"], "n_placed": len(s["placed"]),
                        "n_parts": len(boxes), "placed": s["placed"], "wrong": s["wrong"],
                        "n_wrong": len(s["wrong"]),
                        "error_families": ["wrong_site"] if s["wrong"] else [],
                        "usd_path": f"usd/{fid}/states.usda",
                        "usd_prim": f"/States/s{s['state_id'].replace('-', '_')}",
                        "pointcloud_path": "", "pointcloud_row": -1})
                azimuths = (view_azimuths(split) if split == "test"
                            else list(range(0, 360, train_azimuth_step)))
                for az in azimuths:
                    rel = f"views/{split}/{cls}/{fid}/{az:03d}.png"
                    (root / rel).parent.mkdir(parents=True, exist_ok=True)
                    cv2.imwrite(str(root / rel), _draw(boxes, az))
                    view_rows.append({"view_id": f"{fid}-{az:03d}", "furniture_id": fid,
                                      "class": cls, "split": split, "azimuth": az,
                                      "path": rel})
    # point-cloud shards, rows in state order
    where = {}
    for split, rows in clouds.items():
        n_shards = max(1, -(-len(rows) // shard_rows))
        for i in range(n_shards):
            part = rows[i * shard_rows : (i + 1) * shard_rows]
            if not part:
                continue
            rel = f"pointclouds/{split}-{i:05d}-of-{n_shards:05d}.parquet"
            for r, p in enumerate(part):
                where[p[0]] = (rel, r)
            t = pa.table({
                "state_id": pa.array([p[0] for p in part]),
                "furniture_id": pa.array([p[1] for p in part]),
                "label": pa.array([p[2] for p in part], pa.int8()),
                "points": _fixed_list(np.stack([p[3] for p in part])),
                "normals": _fixed_list(np.stack([p[4] for p in part])),
            }, schema=schema.POINTCLOUDS)
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(t, root / rel)
    for s in state_rows:
        s["pointcloud_path"], s["pointcloud_row"] = where[s["state_id"]]
    furn = pd.DataFrame(furn_rows)
    views = pd.DataFrame(view_rows)
    states = pd.DataFrame(state_rows)
    # pairs: per split and drawn furniture, balanced
    for f in furn.itertuples():
        rng = rng_for(seed, "synthetic-pairs", f.furniture_id)
        own = states[states["furniture_id"] == f.furniture_id]
        complete = own[own["kind"] == "complete"].iloc[0]
        others = furn[(furn["class"] == f._2) & (furn["split"] == f.split)
                      & (furn["furniture_id"] != f.furniture_id)]["furniture_id"]
        other_complete = states[states["furniture_id"].isin(others)
                                & (states["kind"] == "complete")]
        # each other furniture's complete cloud is shown with several drawings of this one
        neg = pd.concat([own[own["kind"] != "complete"], *[other_complete] * other_pairs])
        vids = views[views["furniture_id"] == f.furniture_id]["view_id"].to_numpy()
        kinds = np.where(neg["furniture_id"] != f.furniture_id, "other_furniture",
                         neg["kind"].to_numpy(object))
        hard = (kinds == "other_furniture") | (
            (kinds == "misassembled") & (neg["n_placed"] == neg["n_parts"]).to_numpy())
        n = len(neg)
        nv = vids[rng.integers(0, len(vids), n)]
        pv = np.tile(rng.permutation(vids), -(-n // len(vids)))[:n]
        # difficulty: made up, but of the builder's ranges; own states look alike outside
        own_state = kinds != "other_furniture"
        outline = np.where(own_state, rng.uniform(0.8, 1.0, n), rng.uniform(0.2, 0.7, n))
        lines = np.where(own_state, rng.uniform(0.7, 1.0, n), rng.uniform(0.1, 0.5, n))
        subtle = (outline >= 0.9) & (lines <= 0.9)
        ambiguous = lines >= 0.98
        for i in range(n):
            pair_rows.append({
                "split": f.split, "furniture_id": f.furniture_id, "class": f._2,
                "view_id": nv[i], "state_id": neg["state_id"].iloc[i],
                "state_furniture_id": neg["furniture_id"].iloc[i], "label": 0,
                "negative_kind": kinds[i], "hard": bool(hard[i]),
                "outline_iou": float(outline[i]), "line_f1": float(lines[i]),
                "chamfer": float(1 - outline[i]) / 4, "subtle": bool(subtle[i]),
                "ambiguous": bool(ambiguous[i]), "mined": False})
        n_hard, n_subtle, n_amb = int(hard.sum()), int(subtle.sum()), int(ambiguous.sum())
        for i in range(n):
            pair_rows.append({
                "split": f.split, "furniture_id": f.furniture_id, "class": f._2,
                "view_id": pv[i], "state_id": complete["state_id"],
                "state_furniture_id": f.furniture_id, "label": 1,
                "negative_kind": "positive", "hard": i < n_hard,
                "outline_iou": None, "line_f1": None, "chamfer": None,
                "subtle": i < n_subtle, "ambiguous": i < n_amb, "mined": False})
    pairs = pd.DataFrame(pair_rows)
    order = rng_for(seed, "synthetic-pair-ids").permutation(len(pairs))
    pairs.insert(0, "pair_id", [f"p{order[i]:07d}" for i in range(len(pairs))])
    _write_table(furn, schema.FURNITURE, root / "tables/furniture.parquet")
    _write_table(states, schema.STATES, root / "tables/states.parquet")
    _write_table(views, schema.VIEWS, root / "tables/views.parquet")
    _write_table(pairs, schema.PAIRS, root / "tables/pairs.parquet")
    config = {"layout": layout, "states_per_furniture": states_per_furniture,
              "train_azimuth_step": train_azimuth_step, "other_pairs": other_pairs,
              "shard_rows": shard_rows, "seed": seed}
    fp = hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()
    info = {"name": schema.NAME, "version": VERSION, "fingerprint": fp,
            "release_notes": "synthetic test dataset", "config": config}
    (root / "dataset_info.json").write_text(json.dumps(info, indent=2, sort_keys=True))
    return root


def hash_int(*keys) -> int:
    return int.from_bytes(hashlib.sha256(repr(keys).encode()).digest()[:4], "little")


@pytest.fixture(scope="session")
def synthetic_base(tmp_path_factory) -> Path:
    """A folder ``data/`` holding ``assembly2d/1.0.0/`` (tiny synthetic dataset)."""
    base = tmp_path_factory.mktemp("data")
    write_synthetic_dataset(base)
    return base


@pytest.fixture(scope="session")
def synthetic_root(synthetic_base) -> Path:
    return synthetic_base / schema.NAME / VERSION


@pytest.fixture
def synthetic_data(synthetic_root):
    from benchmark.data import BenchmarkData

    return BenchmarkData(synthetic_root)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="write a synthetic assembly2d dataset")
    ap.add_argument("out")
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--layout", choices=["tiny", "v1"], default="v1")
    a = ap.parse_args()
    print(write_synthetic_dataset(Path(a.out), states_per_furniture=a.states,
                                  layout=V1_LIKE if a.layout == "v1" else TINY))
    sys.exit(0)
