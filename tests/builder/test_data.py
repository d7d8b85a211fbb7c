"""The torch loaders over a real smoke build."""

from __future__ import annotations

import pytest
import torch

from builder.data import PairsDataset, StatesDataset
from builder.errors import DatasetError


def test_states_dataset(smoke_dataset):
    ds = StatesDataset(smoke_dataset, split="train")
    item = ds[0]
    assert item["points"].shape == (2048, 3) and item["points"].dtype == torch.float32
    assert torch.allclose(item["normals"].norm(dim=1), torch.ones(2048), atol=1e-4)
    assert {ds[i]["label"] for i in range(len(ds))} == {0, 1}


def test_pairs_dataset_and_loader(smoke_dataset):
    ds = PairsDataset(smoke_dataset, split="test")
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4)))
    assert batch["image"].shape == (4, 256, 256) and batch["image"].dtype == torch.uint8
    assert batch["points"].shape == (4, 2048, 3)
    hard = PairsDataset(smoke_dataset, split="train", hard=True)
    assert 0 < len(hard) < len(PairsDataset(smoke_dataset, split="train"))


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="not a built dataset"):
        StatesDataset(tmp_path)


def test_pairs_dataset_pickles_for_spawned_workers(tmp_path):
    """DataLoader workers started with spawn pickle the dataset (it once held cv2)."""
    import pickle

    from tests.benchmark.conftest import write_synthetic_dataset

    root = write_synthetic_dataset(tmp_path)
    ds = PairsDataset(root, split="test")
    ds.image(ds.pairs.view_id.iloc[0])  # a warm image cache pickles too
    again = pickle.loads(pickle.dumps(ds))
    assert torch.equal(again[3]["image"], ds[3]["image"])
    loader = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=1,
                                         multiprocessing_context="spawn")
    batch = next(iter(loader))
    assert torch.equal(batch["points"][1], ds[1]["points"])
