"""The version-1 build: determinism, executors, resume, verify, bad input, readers."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from builder import pipeline, schema, versions
from builder.errors import AssetError, ConfigError, UnknownNameError
from builder.loading import load_furniture
from tests.builder.assets_path import ikea_assets

SMOKE = versions.resolve(1, "smoke")
REPO = Path(__file__).resolve().parents[2]


def _cli(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "builder", *args],
        capture_output=True,
        text=True,
        cwd=kw.pop("cwd", REPO),
        **kw,
    )


def test_layout_and_tables(smoke_dataset):
    root = smoke_dataset
    for name in ("MANIFEST", "dataset_info.json", "README.md", "croissant.json"):
        assert (root / name).is_file()
    for name, sch in schema.TABLES.items():
        for split in schema.SPLITS:  # one file per split, each with the table's schema
            t = pq.read_table(root / "tables" / name / f"{split}.parquet")
            assert t.schema.remove_metadata().equals(sch)
            assert set(t.column("split").to_pylist()) <= {split}
    assert not list(root.rglob("*val-*")) and not (root / "views" / "val").exists()
    assert (root / "views" / "validation").is_dir()
    states = schema.read_table(root, "states").to_pandas()
    furniture = schema.read_table(root, "furniture").to_pandas()
    assert sorted(furniture.furniture_id) == sorted(f.id for f in SMOKE.furniture)
    assert states.state_id.is_unique
    per = states.groupby("furniture_id").kind.value_counts().unstack(fill_value=0)
    assert (per["complete"] == 1).all()
    info = json.loads((root / "dataset_info.json").read_text())
    mined = pd.Series({f: c.get("mined_states", 0) for f, c in info["enumeration"].items()})
    # the capped negatives plus the subtle ones mined beyond the cap
    assert ((per["incomplete"] + per["misassembled"]) <= SMOKE.enumeration.cap + mined).all()
    # every state's cloud is where the table says
    for _, row in states.sample(10, random_state=0).iterrows():
        shard = pq.read_table(root / row.pointcloud_path)
        assert shard.column("state_id")[row.pointcloud_row].as_py() == row.state_id
    views = schema.read_table(root, "views").to_pandas()
    assert all((root / p).is_file() for p in views.path)
    test_views = views[views.split == "test"]
    assert sorted(test_views.azimuth.unique()) == list(range(0, 90, SMOKE.view_step))


def test_pairs_balanced_stratified_with_hard_tier(smoke_dataset):
    pairs = schema.read_table(smoke_dataset, "pairs").to_pandas()
    assert pairs.pair_id.is_unique
    for (_, fid), g in pairs.groupby(["split", "furniture_id"]):
        assert (g.label == 1).sum() == (g.label == 0).sum()
        assert set(g[g.label == 0].negative_kind) <= {
            "incomplete",
            "misassembled",
            "other_furniture",
        }
        pos = g[g.label == 1]
        assert (pos.state_furniture_id == fid).all() and pos.state_id.nunique() == 1
    assert pairs.hard.any()
    hard = pairs[pairs.hard & (pairs.label == 0)]
    assert set(hard.negative_kind) <= {"misassembled", "other_furniture"}
    states = schema.read_table(smoke_dataset, "states").to_pandas().set_index("state_id")
    mis = hard[hard.negative_kind == "misassembled"]
    assert (
        states.loc[mis.state_id, "n_placed"].values == states.loc[mis.state_id, "n_parts"].values
    ).all()


def test_pairs_difficulty_and_tiers(smoke_dataset):
    pairs = schema.read_table(smoke_dataset, "pairs").to_pandas()
    tiers = SMOKE.tiers
    neg, pos = pairs[pairs.label == 0], pairs[pairs.label == 1]
    assert pos[["outline_iou", "line_f1", "chamfer"]].isna().all().all()
    own = neg[neg.negative_kind != "other_furniture"]
    assert own[["outline_iou", "line_f1", "chamfer"]].notna().all().all()
    assert own.outline_iou.between(0, 1).all() and own.line_f1.between(0, 1).all()
    measured = neg.dropna(subset=["outline_iou", "line_f1"])
    want = (measured.outline_iou >= tiers.subtle_outline_iou - 1e-6) & (
        measured.line_f1 <= tiers.subtle_line_f1 + 1e-6)
    assert (measured.subtle == want).all()
    assert (measured.ambiguous == (measured.line_f1 >= tiers.ambiguous_line_f1 - 1e-6)).all()
    assert neg[neg.mined].subtle.all()
    assert not pos.mined.any()
    # as many positives as negatives in each tier, per drawn furniture
    for _, g in pairs.groupby(["split", "furniture_id"]):
        for tier in ("subtle", "ambiguous"):
            n = int((g[tier] & (g.label == 0)).sum())
            assert int((g[tier] & (g.label == 1)).sum()) == n
    # the mined negatives follow the stratified ones (pair ids n00000... in order)
    for _, g in neg.groupby(["split", "furniture_id"]):
        ids = g.sort_values("pair_id")
        assert not ids.mined.iloc[: (~ids.mined).sum()].any()


@pytest.mark.slow
def test_minor_version_keeps_the_previous_pairs(smoke_dataset, tmp_path):
    """1.1.0 adds columns, states and mined pairs; the pairs without tiers (1.0.0's, in
    today's layout: the same config with no tiers) stay as they were."""
    cfg = dataclasses.replace(SMOKE, tiers=None,
                              mined_subtle_per_furniture=dict.fromkeys(schema.SPLITS, 0))
    old = pipeline.build(cfg, out=tmp_path, assets=str(ikea_assets()), workers=2,
                         progress=False)
    a = schema.read_table(old, "pairs").to_pandas()
    b = schema.read_table(smoke_dataset, "pairs").to_pandas().set_index("pair_id")
    cols = ["view_id", "state_id", "label", "negative_kind", "hard"]
    assert (b.loc[a.pair_id, cols].reset_index(drop=True) == a[cols]).all().all()
    assert a[["outline_iou", "line_f1"]].isna().all().all() and not a.subtle.any()
    sa = schema.read_table(old, "states").to_pandas()
    sb = schema.read_table(smoke_dataset, "states").to_pandas().set_index("state_id")
    assert (sb.loc[sa.state_id, "pointcloud_row"].to_numpy() == sa.pointcloud_row).all()


def test_dataset_info_and_card(smoke_dataset):
    info = json.loads((smoke_dataset / "dataset_info.json").read_text())
    assert info["version"] == f"{SMOKE.version}+smoke"
    assert info["release_notes"] and len(info["fingerprint"]) == 64
    for counts in info["enumeration"].values():
        assert counts["total_before_cap"] >= counts["total_after_cap"]
    assert sum(v["states"] for v in info["splits"].values()) == sum(info["counts"]["kind"].values())
    card = (smoke_dataset / "README.md").read_text()
    assert card.startswith("---\n") and "Table 4.2" in card
    assert str(info["splits"]["train"]["states"]) in card


def test_verify_intact_and_tampered(smoke_out, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(smoke_out / "assembly2d" / f"{SMOKE.version}+smoke", copy)
    assert pipeline.verify(copy) == []
    assert _cli("verify", str(copy)).returncode == 0
    png = next((copy / "views").rglob("*.png"))
    png.write_bytes(png.read_bytes() + b"x")
    (copy / "extra.txt").write_text("hi")
    mcap = next((copy / "mcap").glob("*.mcap"))
    mcap.unlink()
    out = _cli("verify", str(copy))
    assert out.returncode != 0
    assert f"{png}: changed" in out.stderr
    assert "extra.txt: extra file" in out.stderr
    assert f"{mcap}: missing" in out.stderr
    assert "Traceback" not in out.stderr


def _same_manifest(a: Path, b: Path) -> None:
    """Equal MANIFESTs, or an assertion that names the files that differ."""
    la, lb = a.read_text().splitlines(), b.read_text().splitlines()
    diff = sorted(set(la) ^ set(lb))
    assert not diff, "files differ: " + ", ".join(sorted({d[66:] for d in diff}))


def test_same_manifest_with_one_worker(smoke_out, tmp_path):
    other = pipeline.build(
        SMOKE, out=tmp_path, assets=str(ikea_assets()), workers=1, progress=False
    )
    mine = smoke_out / "assembly2d" / f"{SMOKE.version}+smoke"
    _same_manifest(mine / "MANIFEST", other / "MANIFEST")


def test_same_manifest_with_ray(smoke_out, tmp_path):
    pytest.importorskip("ray")
    other = pipeline.build(
        SMOKE, out=tmp_path, assets=str(ikea_assets()), workers=2, executor="ray", progress=False
    )
    mine = smoke_out / "assembly2d" / f"{SMOKE.version}+smoke"
    _same_manifest(mine / "MANIFEST", other / "MANIFEST")


def test_resume_after_sigkill(smoke_out, tmp_path):
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "builder",
        "build",
        "--version",
        "1",
        "--profile",
        "smoke",
        "--out",
        str(out),
        "--assets",
        str(ikea_assets()),
        "--workers",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    units = out / "assembly2d" / f"{SMOKE.version}+smoke" / ".build" / "units"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (
        units.is_dir() and len(list(units.glob("*.json"))) >= 2
    ):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    built = out / "assembly2d" / f"{SMOKE.version}+smoke"
    assert units.is_dir() and not (built / "MANIFEST").exists()
    done = len(list(units.glob("*.json")))
    assert 1 <= done < len(SMOKE.furniture)
    assert _cli(*cmd[3:]).returncode == 0
    _same_manifest(
        smoke_out / "assembly2d" / f"{SMOKE.version}+smoke" / "MANIFEST",
        out / "assembly2d" / f"{SMOKE.version}+smoke" / "MANIFEST",
    )
    assert not (out / "assembly2d" / f"{SMOKE.version}+smoke" / ".build").exists()


def test_rebuild_of_complete_dataset_is_a_no_op(smoke_out):
    root = smoke_out / "assembly2d" / f"{SMOKE.version}+smoke"
    before = (root / "MANIFEST").stat().st_mtime_ns
    pipeline.build(SMOKE, out=smoke_out, assets=str(ikea_assets()), progress=False)
    assert (root / "MANIFEST").stat().st_mtime_ns == before


def test_unknown_version_and_profile():
    with pytest.raises(UnknownNameError, match="did you mean|known"):
        versions.resolve(7)
    with pytest.raises(ConfigError):
        versions.resolve("one")
    with pytest.raises(UnknownNameError, match="smoke"):
        versions.resolve(1, "smok")
    out = _cli("build", "--version", "9")
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_out_with_other_files_is_refused(tmp_path):
    (tmp_path / "thesis.tex").write_text("mine")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = _cli(
        "build",
        "--version",
        "1",
        "--profile",
        "smoke",
        "--out",
        str(tmp_path),
        "--assets",
        str(ikea_assets()),
    )
    assert out.returncode != 0 and "not a dataset folder" in out.stderr
    assert "Traceback" not in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def _copy_assets(tmp_path, ids):
    dst = tmp_path / "assets"
    dst.mkdir()
    for fid in ids:
        shutil.copy(ikea_assets() / f"{fid}.xml", dst)
        shutil.copytree(ikea_assets() / fid, dst / fid)
    return dst


def test_wrong_checksum_is_refused(tmp_path):
    src = _copy_assets(tmp_path, ["table_lack_0825", "chair_bernhard_0146"])
    stl = src / "table_lack_0825" / "leg3.stl"
    data = bytearray(stl.read_bytes())
    data[100] ^= 1
    stl.write_bytes(bytes(data))
    out = _cli(
        "build",
        "--version",
        "1",
        "--furniture",
        "table_lack_0825",
        "chair_bernhard_0146",
        "--out",
        str(tmp_path / "out"),
        "--assets",
        str(src),
        "--quiet",
    )
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "checksum mismatch" in out.stderr and "leg3.stl" in out.stderr
    with pytest.raises(AssetError):
        load_furniture("table_lack_0825", str(src), verify_pinned=True)


def test_missing_assets_is_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ASSEMBLY2D_ASSETS"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "empty")
    out = _cli("build", "--version", "1", "--out", str(tmp_path / "out"), env=env)
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "--assets" in out.stderr and "ASSEMBLY2D_ASSETS" in out.stderr
    assert not (tmp_path / "out").exists()


def test_keep_going_records_failure(tmp_path):
    src = _copy_assets(tmp_path, ["table_lack_0825", "chair_bernhard_0146"])
    (src / "table_lack_0825" / "leg1.stl").unlink()
    args = [
        "build",
        "--version",
        "1",
        "--furniture",
        "table_lack_0825",
        "chair_bernhard_0146",
        "--out",
        str(tmp_path / "out"),
        "--assets",
        str(src),
        "--quiet",
    ]
    plain = _cli(*args)
    assert plain.returncode != 0 and "leg1.stl" in plain.stderr and "Traceback" not in plain.stderr
    kept = _cli(*args, "--keep-going")
    assert kept.returncode != 0  # the dataset is there, but the failure is not hidden
    root = tmp_path / "out" / "assembly2d" / f"{SMOKE.version}+custom"
    info = json.loads((root / "dataset_info.json").read_text())
    assert [f["furniture_id"] for f in info["failures"]] == ["table_lack_0825"]
    assert "leg1.stl" in info["failures"][0]["error"]
    assert [f["furniture_id"] for f in info["furniture"]] == ["chair_bernhard_0146"]
    assert pipeline.verify(root) == []


def test_point_clouds_read_by_pandas_and_datasets(smoke_dataset):
    shard = sorted((smoke_dataset / "pointclouds").glob("*.parquet"))[0]
    df = pd.read_parquet(shard)
    assert len(df.points.iloc[0]) == schema.N_POINTS and len(df.points.iloc[0][0]) == 3
    datasets = pytest.importorskip("datasets")
    ds = datasets.load_dataset("parquet", data_files=str(shard), split="train")
    row = ds.with_format("numpy")[0]
    assert row["points"].shape == (schema.N_POINTS, 3)
    assert row["normals"].shape == (schema.N_POINTS, 3)


def test_version2_smoke_needs_no_assets(tmp_path, smoke2_dataset):
    # the command line with no assets reachable, against the session's in-process build
    # (also made without assets): the same bytes from two builds
    env = {k: v for k, v in os.environ.items() if k != "ASSEMBLY2D_ASSETS"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "no-cache")
    out = _cli(
        "build", "--version", "2", "--profile", "smoke", "--out", str(tmp_path / "a"),
        "--quiet", "--workers", "2", env=env,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    runs = [tmp_path / "a" / "assembly2d" / f"{versions.resolve(2).version}+smoke", smoke2_dataset]
    assert (runs[0] / "MANIFEST").read_bytes() == (runs[1] / "MANIFEST").read_bytes()
    assert pipeline.verify(runs[0]) == []
    furniture = schema.read_table(runs[0], "furniture").to_pandas()
    assert set(furniture.split) == {"train", "validation", "test"}
    assert furniture.furniture_id.str.contains("_proc_").all()
    info = json.loads((runs[0] / "dataset_info.json").read_text())
    assert any("procedural" in s["name"] for s in info["sources"])
    states = schema.read_table(runs[0], "states").to_pandas()
    assert (states.groupby("furniture_id").kind.apply(lambda k: (k == "complete").sum()) == 1).all()


def test_built_usd_passes_compliance_and_export(smoke_dataset, tmp_path):
    from pxr import Sdf, Usd

    from builder import usd

    states = schema.read_table(smoke_dataset, "states").to_pandas()
    row = states[states.furniture_id == "chair_ivar_0668"].iloc[3]
    path = smoke_dataset / row.usd_path
    assert usd.check(path) == []
    assert usd.check(path.parent / "parts.usda") == []
    layer = Sdf.Layer.FindOrOpen(str(path))  # held: a spec of a released layer is dormant
    spec = layer.GetPrimAtPath(row.usd_prim)
    assert spec and spec.attributes["assembly2d:stateId"].default == row.state_id
    stage = usd.open_state(path, row.state_id)
    root = stage.GetDefaultPrim()
    assert root.GetAttribute("assembly2d:stateId").Get() == row.state_id
    assert [c.GetName() for c in root.GetChildren()] == [usd.part_prim_name(i) for i in row.placed]
    assert Usd.ModelAPI(root).GetAssetVersion() == smoke_dataset.name
    out = tmp_path / "one.usda"
    res = _cli("export-usd", row.state_id, "--out", str(out), "--assets", str(ikea_assets()))
    assert res.returncode == 0, res.stderr
    assert usd.check(out) == []
    bad = _cli(
        "export-usd",
        "chair_ivar_0668-m02-0000000000",
        "--out",
        str(out),
        "--assets",
        str(ikea_assets()),
    )
    assert bad.returncode != 0 and "Traceback" not in bad.stderr


def test_built_mcap_reads_back(smoke_dataset):
    from mcap.reader import make_reader

    path = smoke_dataset / "mcap" / "chair_ivar_0668.mcap"
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        topics = {}
        for schema_, channel, message in reader.iter_messages():
            topics.setdefault(channel.topic, []).append((schema_.name, json.loads(message.data)))
    assert [m["n_placed"] for _, m in topics["/assembly/step"]] == [1, 2, 3, 4, 5]
    assert {s for s, _ in topics["/assembly/pointcloud"]} == {"foxglove.PointCloud"}
    assert topics["/assembly/drawing"][0][0] == "foxglove.CompressedImage"
