import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from benchmark.data import BenchmarkData, find_dataset
from benchmark.registry import get_task
from benchmark.tasks import hard_mask
from builder import reader as reader_mod
from builder.errors import DatasetError


def test_conformity_is_the_builder_pairs(synthetic_data, synthetic_root):
    table = pq.read_table(synthetic_root / "tables/pairs.parquet").to_pandas()
    for split in ("train", "test"):
        ps = get_task("conformity").pairs(synthetic_data, split)
        want = table[table["split"] == split].sort_values("pair_id").reset_index(drop=True)
        pd.testing.assert_frame_equal(ps.frame, want[ps.frame.columns], check_dtype=False)
        assert list(ps.pair_ids) == sorted(ps.pair_ids)
        assert ps.labels.sum() * 2 == len(ps)


def test_test_furniture_is_unseen(synthetic_data):
    task = get_task("conformity")
    train = set(task.pairs(synthetic_data, "train").frame["furniture_id"])
    test = set(task.pairs(synthetic_data, "test").frame["furniture_id"])
    assert train and test and not train & test
    assert task.eval_split == "test" and task.train_split == "train"


def test_thesis_pairing(synthetic_data, synthetic_root):
    ps = get_task("conformity-thesis").pairs(synthetic_data, "test")
    f = ps.frame
    st = synthetic_data.states.set_index("state_id")
    vw = synthetic_data.views.set_index("view_id")
    assert f["pair_id"].is_unique
    # drawn furniture's views, clouds from its class and split
    assert (vw.loc[f["view_id"], "furniture_id"].to_numpy() == f["furniture_id"]).all()
    assert (st.loc[f["state_id"], "class"].to_numpy() == f["class"]).all()
    assert (st.loc[f["state_id"], "split"] == "test").all()
    # positive iff the drawn furniture's complete state
    complete = st.loc[f["state_id"], "kind"].to_numpy() == "complete"
    own = f["state_furniture_id"] == f["furniture_id"]
    assert ((f["label"] == 1) == (complete & own)).all()
    # every state of the class paired once with each drawn furniture (except its positive)
    for fid, g in f[f["label"] == 0].groupby("furniture_id"):
        cls = g["class"].iloc[0]
        pool = st[(st["class"] == cls) & (st["split"] == "test")]
        assert len(g) == len(pool) - 1 == g["state_id"].nunique()
        assert (f[(f["furniture_id"] == fid)]["label"] == 1).sum() == len(g)  # balanced
    kinds = np.where(own, st.loc[f["state_id"], "kind"], "other_furniture")
    neg = f["label"] == 0
    assert (f.loc[neg, "negative_kind"].to_numpy() == kinds[neg.to_numpy()]).all()
    # deterministic across openings
    again = get_task("conformity-thesis").pairs(BenchmarkData(synthetic_root), "test").frame
    pd.testing.assert_frame_equal(f, again)


def test_progress_pairing(synthetic_data, synthetic_root, monkeypatch):
    """conformity-progress: a furniture's own drawings and states, label 1 iff correct so
    far, balanced per furniture, at most PROGRESS_NEGATIVES negatives each, seeded."""
    from benchmark import tasks

    st = synthetic_data.states.set_index("state_id")
    vw = synthetic_data.views.set_index("view_id")
    for split in ("train", "test"):
        f = get_task("conformity-progress").pairs(synthetic_data, split).frame
        assert f["pair_id"].is_unique and len(f)
        assert (st.loc[f["state_id"], "furniture_id"].to_numpy() == f["furniture_id"]).all()
        assert (vw.loc[f["view_id"], "furniture_id"].to_numpy() == f["furniture_id"]).all()
        assert (st.loc[f["state_id"], "split"] == split).all()
        assert (vw.loc[f["view_id"], "split"] == split).all()
        kind = st.loc[f["state_id"], "kind"].to_numpy()
        assert ((f["label"] == 1).to_numpy() == (kind != "misassembled")).all()
        assert {"complete", "incomplete"} <= set(kind[f["label"].to_numpy() == 1])
        for fid, g in f.groupby("furniture_id"):
            neg = g[g["label"] == 0]
            assert (g["label"] == 1).sum() == len(neg) == neg["state_id"].nunique()
            have = ((st["furniture_id"] == fid) & (st["split"] == split)
                    & (st["kind"] == "misassembled")).sum()
            assert len(neg) == min(have, tasks.PROGRESS_NEGATIVES)
        full = (st.loc[f["state_id"], "n_placed"] == st.loc[f["state_id"], "n_parts"]).to_numpy()
        assert (f["hard"].to_numpy() == ((f["label"] == 1).to_numpy() | full)).all()
    again = get_task("conformity-progress").pairs(BenchmarkData(synthetic_root), "test").frame
    pd.testing.assert_frame_equal(f, again)
    # the cap picks a seeded subset of each furniture's misassembled states
    monkeypatch.setattr(tasks, "PROGRESS_NEGATIVES", 3)
    small = tasks.ConformityProgress().build(BenchmarkData(synthetic_root), "test")
    assert (small[small["label"] == 0].groupby("furniture_id").size() <= 3).all()
    assert set(small["state_id"]) <= set(st.index[st["split"] == "test"])


def test_reader_pairing(synthetic_data, synthetic_root, monkeypatch):
    """conformity-reader: conformity-progress's pairs, plus per furniture up to
    READER_NEGATIVES of its positive states of two or more parts, each with another
    furniture's drawing of the same class and azimuth, label 0; seeded."""
    from benchmark import tasks

    st = synthetic_data.states.set_index("state_id")
    vw = synthetic_data.views.set_index("view_id")
    for split in ("train", "test"):
        f = get_task("conformity-reader").pairs(synthetic_data, split).frame
        base = get_task("conformity-progress").pairs(synthetic_data, split).frame
        assert f["pair_id"].is_unique
        is_read = f["pair_id"].str.contains("/read/").to_numpy()
        pd.testing.assert_frame_equal(f[~is_read].reset_index(drop=True),
                                      base.reset_index(drop=True))
        read = f[is_read]
        assert len(read)
        assert (read["label"] == 0).all() and (read["negative_kind"] == "other_furniture").all()
        assert (read["furniture_id"] != read["state_furniture_id"]).all()
        assert (vw.loc[read["view_id"], "furniture_id"].to_numpy() == read["furniture_id"]).all()
        assert (vw.loc[read["view_id"], "split"] == split).all()
        assert (st.loc[read["state_id"], "furniture_id"].to_numpy()
                == read["state_furniture_id"]).all()
        assert (st.loc[read["state_id"], "kind"] != "misassembled").all()
        assert (st.loc[read["state_id"], "n_placed"] >= 2).all()
        cls_of = synthetic_data.states.groupby("furniture_id")["class"].first()
        assert (cls_of.loc[read["furniture_id"]].to_numpy()
                == cls_of.loc[read["state_furniture_id"]].to_numpy()).all()
        # only the drawing differs from a positive of the state's own furniture
        pos = base[base["label"] == 1]
        own = set(zip(pos["state_id"], vw.loc[pos["view_id"], "azimuth"], strict=True))
        assert set(zip(read["state_id"], vw.loc[read["view_id"], "azimuth"], strict=True)) <= own
        assert (read.groupby("state_furniture_id").size() <= tasks.READER_NEGATIVES).all()
    again = get_task("conformity-reader").pairs(BenchmarkData(synthetic_root), "test").frame
    pd.testing.assert_frame_equal(f, again)
    monkeypatch.setattr(tasks, "READER_NEGATIVES", 2)
    small = tasks.ConformityReader().build(BenchmarkData(synthetic_root), "test")
    assert (small[small["pair_id"].str.contains("/read/")]
            .groupby("state_furniture_id").size() <= 2).all()


def test_unknown_split(synthetic_data):
    with pytest.raises(Exception, match="did you mean 'test'"):
        get_task("conformity").pairs(synthetic_data, "tests")


def test_samples_and_clouds(synthetic_data, synthetic_root, monkeypatch):
    ps = get_task("conformity").pairs(synthetic_data, "test")
    reads = []
    real = pq.read_table
    monkeypatch.setattr(reader_mod.pq, "read_table",
                        lambda p, **kw: reads.append(str(p)) or real(p, **kw))
    samples = list(ps.iter_samples())
    shards = [r for r in reads if "pointclouds" in r]
    assert len(shards) == len(set(shards))  # each shard read once
    s = samples[7]
    assert s.pair_id == ps.pair_ids[7] and s.index == 7
    assert s.image.shape == (256, 256) and s.image.dtype == np.uint8
    assert s.points.shape == (2048, 3) and s.points.dtype == np.float32
    assert s.normals.shape == (2048, 3)
    loc = synthetic_data.states.set_index("state_id").loc[s.pair["state_id"]]
    shard = real(synthetic_root / loc["pointcloud_path"]).to_pandas()
    row = shard.iloc[loc["pointcloud_row"]]
    assert row["state_id"] == s.pair["state_id"]
    assert np.array_equal(np.stack(row["points"]).astype(np.float32), s.points)
    n_before = len(reads)
    ps.clouds()  # cached: no shard read
    assert not [r for r in reads[n_before:] if "pointclouds" in r]
    assert np.array_equal(ps[7].points, s.points)


def test_rows_by_state_group_every_pair_under_its_cloud(synthetic_data):
    ps = get_task("conformity").pairs(synthetic_data, "test")
    state_ids, rows = ps.rows_by_state()
    sid = ps.frame["state_id"].to_numpy(str)
    assert list(state_ids) == sorted(set(sid)) and len(rows) == len(state_ids)
    assert sorted(np.concatenate(rows).tolist()) == list(range(len(ps)))
    for s, r in zip(state_ids, rows, strict=True):
        np.testing.assert_array_equal(r, np.flatnonzero(sid == s))  # ascending, all of s


def test_group_order_runs_each_group_in_position_order():
    from benchmark.data import group_order

    inverse = np.array([2, 0, 2, 3, 0, 2])  # group 1 has no position
    order, bounds = group_order(inverse, 4)
    assert bounds.tolist() == [0, 2, 2, 5, 6]
    groups = [order[bounds[g]:bounds[g + 1]].tolist() for g in range(4)]
    assert groups == [[1, 4], [], [0, 2, 5], [3]]
    assert order[bounds[2]:bounds[4]].tolist() == [0, 2, 5, 3]  # a run of groups


def test_hard_mask_adds_positives():
    f = pd.DataFrame({"label": [1, 1, 0, 0], "hard": [False, False, True, False]})
    assert hard_mask(f).tolist() == [True, True, True, False]
    f = pd.DataFrame({"label": [1, 1, 0, 0], "hard": [True, False, True, False]})
    assert hard_mask(f).tolist() == [True, False, True, False]


def test_find_dataset_newest(tmp_path):
    for v in ("1.0.0", "1.2.0", "1.10.0", "2.0.0-rc"):
        d = tmp_path / "assembly2d" / v
        d.mkdir(parents=True)
        (d / "dataset_info.json").write_text("{}")
    (tmp_path / "assembly2d" / "3.0.0").mkdir()  # not built: no dataset_info.json
    assert find_dataset(tmp_path).name == "1.10.0"
    with pytest.raises(DatasetError, match="no built dataset"):
        find_dataset(tmp_path / "nothing")


def test_bad_datasets(tmp_path, synthetic_root):
    with pytest.raises(DatasetError, match="no dataset_info.json"):
        BenchmarkData(tmp_path)
    (tmp_path / "dataset_info.json").write_text(json.dumps({"name": "x", "version": "1"}))
    with pytest.raises(DatasetError, match="fingerprint"):
        BenchmarkData(tmp_path)
    (tmp_path / "dataset_info.json").write_text(
        json.dumps({"name": "x", "version": "1", "fingerprint": "f"}))
    d = BenchmarkData(tmp_path)
    with pytest.raises(DatasetError, match="missing table"):
        d.pairs  # noqa: B018
    (tmp_path / "tables").mkdir()
    t = pq.read_table(synthetic_root / "tables/pairs.parquet").drop_columns(["hard"])
    pq.write_table(t, tmp_path / "tables/pairs.parquet")
    with pytest.raises(DatasetError, match="missing columns hard"):
        BenchmarkData(tmp_path).pairs  # noqa: B018
    # a 1.0.0 table (no difficulty columns) reads, with no difficulty and no tiers
    old = pq.read_table(synthetic_root / "tables/pairs.parquet").drop_columns(
        ["outline_iou", "line_f1", "chamfer", "subtle", "ambiguous", "mined"])
    pq.write_table(old, tmp_path / "tables/pairs.parquet")
    p = BenchmarkData(tmp_path).pairs
    assert p.outline_iou.isna().all() and not p.subtle.any() and not p.mined.any()
    d = BenchmarkData(synthetic_root)
    with pytest.raises(DatasetError, match="not in tables/states.parquet"):
        d.clouds(["no-such-state"])
