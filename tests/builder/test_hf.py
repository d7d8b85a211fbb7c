"""``export-hf``: a folder that ``datasets.load_dataset`` loads with typed features and splits."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from builder import hf, schema
from builder.errors import ConfigError

datasets = pytest.importorskip("datasets")


@pytest.fixture(scope="module")
def exported(smoke_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("hf") / "assembly2d-hf"
    res = subprocess.run(
        [sys.executable, "-m", "builder", "export-hf", str(smoke_dataset), "--out", str(out),
         "--quiet"],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return out


def test_load_dataset_gives_splits_and_features(exported, smoke_dataset, tmp_path):
    ds = datasets.load_dataset(str(exported), cache_dir=str(tmp_path / "cache"))
    assert set(ds) == {"train", "validation", "test"}
    pairs = schema.read_table(smoke_dataset, "pairs").to_pandas()
    for split in ds:
        assert ds[split].num_rows == int((pairs.split == split).sum())
    f = ds["train"].features
    assert isinstance(f["image"], datasets.Image)
    assert f["label"].names == ["nonconforming", "conforming"]
    assert f["negative_kind"].names == list(schema.PAIR_KINDS)
    row = ds["test"].with_format("numpy")[0]
    assert row["points"].shape == (2048, 3) and row["points"].dtype == np.float32
    assert row["normals"].shape == (2048, 3)
    img = ds["test"][0]["image"]  # decoded to PIL
    assert img.size == (256, 256)


def test_rows_match_the_build(exported, smoke_dataset, tmp_path):
    from builder.data import PairsDataset

    ds = datasets.load_dataset(str(exported), split="validation", cache_dir=str(tmp_path / "c"))
    ref = PairsDataset(smoke_dataset, split="val")  # the old name still works
    assert ds.num_rows == len(ref)
    by_id = {p: i for i, p in enumerate(ref.pairs.pair_id)}
    for i in (0, ds.num_rows // 2, ds.num_rows - 1):
        row = ds.with_format("numpy")[i]
        item = ref[by_id[row["pair_id"]]]
        assert row["label"] == item["label"]
        assert schema.PAIR_KINDS[row["negative_kind"]] == item["negative_kind"]
        np.testing.assert_array_equal(row["points"], item["points"].numpy())
        np.testing.assert_array_equal(
            np.asarray(ds[i]["image"].convert("L")), item["image"].numpy()
        )
    assert row["pair_id"].startswith("validation-")


def test_same_bytes_twice_and_refuses_a_used_folder(exported, smoke_dataset, tmp_path):
    again = hf.export(smoke_dataset, tmp_path / "again", progress=False)
    names = sorted(p.relative_to(exported).as_posix() for p in exported.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(again).as_posix() for p in again.rglob("*") if p.is_file())
    for n in names:
        assert (exported / n).read_bytes() == (again / n).read_bytes(), n
    with pytest.raises(ConfigError, match="not an empty folder"):
        hf.export(smoke_dataset, again, progress=False)
    assert not list(tmp_path.glob(".again.partial-*"))
