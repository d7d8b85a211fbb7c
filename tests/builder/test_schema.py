"""Split names and reading index tables of either layout."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from builder import schema
from builder.errors import DatasetError, UnknownNameError


def test_split_names_and_alias():
    assert schema.SPLITS == ("train", "validation", "test")
    assert schema.split_name("val") == "validation" == schema.split_name("validation")
    with pytest.raises(UnknownNameError, match="did you mean 'validation'"):
        schema.split_name("validaton")
    # the draws of validation are keyed as in 1.0.0
    assert schema.split_seed_key("validation") == "val" and schema.split_seed_key("test") == "test"


def _furniture_rows(splits):
    row = {f.name: 0 for f in schema.FURNITURE}
    return [row | {"furniture_id": f"f{i}", "split": s, "class": "table", "family": "x",
                   "source": "s", "license": "MIT"} for i, s in enumerate(splits)]  # fmt: skip


def test_read_table_per_split_files(tmp_path):
    for split in schema.SPLITS:
        path = tmp_path / schema.table_path("furniture", split)
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = _furniture_rows([split] * (2 if split == "train" else 1))
        pq.write_table(pa.Table.from_pylist(rows, schema=schema.FURNITURE), path)
    t = schema.read_table(tmp_path, "furniture")
    assert t.column("split").to_pylist() == ["train", "train", "validation", "test"]


def test_read_table_of_a_1_0_0_build_renames_val(tmp_path):
    (tmp_path / "tables").mkdir()
    rows = _furniture_rows(["train", "val", "test"])
    pq.write_table(
        pa.Table.from_pylist(rows, schema=schema.FURNITURE), tmp_path / "tables/furniture.parquet"
    )
    t = schema.read_table(tmp_path, "furniture")
    assert t.column("split").to_pylist() == ["train", "validation", "test"]
    assert t.schema.remove_metadata().equals(schema.FURNITURE)
    with pytest.raises(DatasetError, match="missing table"):
        schema.read_table(tmp_path, "states")


def test_superseded_versions_point_to_their_successor():
    from builder import versions
    from builder.errors import ConfigError

    assert versions.resolve(1).version == "1.4.0" and versions.resolve(2).version == "2.3.0"
    assert versions.resolve("1.1").version == "1.1.0"  # still builds
    assert versions.resolve("1.2").version == "1.2.0"
    for old, new in (("1.0.0", "1.1.0"), ("2.0", "2.1.0")):
        with pytest.raises(ConfigError, match=f"superseded by {new}"):
            versions.resolve(old)
    # the same records: furniture, splits (renamed), seeds and counts of 1.0.0
    v100, v110 = versions.VERSIONS["1.0.0"], versions.VERSIONS["1.1.0"]
    assert [(f.id, schema.split_name(f.split)) for f in v100.furniture] == [
        (f.id, f.split) for f in v110.furniture
    ]
    assert (v100.seed, v100.n_points, v100.enumeration) == (v110.seed, v110.n_points,
                                                           v110.enumeration)  # fmt: skip


def test_a_late_version_field_leaves_older_configs_and_fingerprints_as_they_were():
    """1.2.0 / 2.2.0 differ from 1.1.0 / 2.1.0 by ``render_merge_faces`` alone; the field is
    not in the older configs' dicts (their dataset_info, fingerprints and bytes)."""
    import dataclasses

    from builder import versions

    for old, new in (("1.1.0", "1.2.0"), ("2.1.0", "2.2.0")):
        a, b = versions.VERSIONS[old], versions.VERSIONS[new]
        assert "render_merge_faces" not in a.to_dict() and a.render_merge_faces == 0
        assert b.to_dict()["render_merge_faces"] == b.render_merge_faces > 0
        same = dataclasses.replace(
            b, version=a.version, release_date=a.release_date,
            release_notes=a.release_notes, render_merge_faces=0,
        )
        assert same == a
        for name in ("mine_stop_after", "mine_min_rate", "mine_cheap_slack"):
            assert name not in a.to_dict() and name not in b.to_dict()


def test_the_mining_stop_of_1_3_0_and_2_3_0_changes_only_the_test_mining():
    """1.3.0 / 2.3.0: 1.2.0 / 2.2.0 with the mining stop and more test mining, nothing else
    (so every capped state and regular pair, and train and validation mining, are kept)."""
    import dataclasses

    from builder import versions

    for old, new in (("1.2.0", "1.3.0"), ("2.2.0", "2.3.0")):
        a, b = versions.VERSIONS[old], versions.VERSIONS[new]
        assert b.to_dict()["mine_stop_after"] == 200 and 0 < b.to_dict()["mine_min_rate"] <= 0.02
        assert b.mined_subtle_per_furniture["test"] > a.mined_subtle_per_furniture["test"]
        for split in ("train", "validation"):
            assert b.mined_subtle_per_furniture[split] == a.mined_subtle_per_furniture[split]
            assert b.mine_candidates_per_subtle[split] == a.mine_candidates_per_subtle[split]
            # the stop is first checked after 200 tries: train and validation try fewer
            assert (b.mined_subtle_per_furniture[split] * b.mine_candidates_per_subtle[split]
                    <= b.mine_stop_after)
        same = dataclasses.replace(
            b, version=a.version, release_date=a.release_date, release_notes=a.release_notes,
            mine_stop_after=0, mine_min_rate=0.0,
            mined_subtle_per_furniture=a.mined_subtle_per_furniture,
            mine_candidates_per_subtle=a.mine_candidates_per_subtle,
        )
        assert same == a


def test_1_4_0_changes_only_the_miners_slack_the_test_mining_budget_and_the_part_scenes():
    """1.4.0: 1.3.0 with a narrower cheap-outline slack, fewer test states tried per
    negative wanted, and low-poly states drawn from cached world-frame part scenes; the
    quota, the stop rule, train and validation budgets are kept."""
    import dataclasses

    from builder import difficulty, versions

    a, b = versions.VERSIONS["1.3.0"], versions.VERSIONS["1.4.0"]
    assert "mine_cheap_slack" not in a.to_dict() and "render_world_parts" not in a.to_dict()
    assert b.to_dict()["render_world_parts"] is True and a.render_world_parts is False
    assert a.mine_cheap_slack == difficulty.CHEAP_SLACK > b.to_dict()["mine_cheap_slack"] > 0
    assert b.mine_candidates_per_subtle["test"] < a.mine_candidates_per_subtle["test"]
    assert b.mined_subtle_per_furniture == a.mined_subtle_per_furniture
    same = dataclasses.replace(
        b, version=a.version, release_date=a.release_date, release_notes=a.release_notes,
        mine_cheap_slack=a.mine_cheap_slack,
        mine_candidates_per_subtle=a.mine_candidates_per_subtle, render_world_parts=False,
    )
    assert same == a
    # version 2 keeps 2.3.0's mining
    assert "mine_cheap_slack" not in versions.resolve(2).to_dict()
    assert "render_world_parts" not in versions.resolve(2).to_dict()
