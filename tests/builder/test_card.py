import re

import pytest
import yaml

from builder import card
from builder.errors import DatasetError
from tests.builder.conftest import dataset_info, make_boxes, write_mini_dataset


def _front(text):
    assert text.startswith("---\n")
    head, body = text[4:].split("\n---\n", 1)
    return yaml.safe_load(head), body


def test_card_front_matter_and_datasheet_sections():
    info = dataset_info()
    text = card.render(info)
    meta, body = _front(text)
    assert meta["license"] == "mit" and meta["size_categories"] == ["n<1K"]
    assert "robotics" in meta["task_categories"] and "point-cloud" in meta["tags"]
    configs = {c["config_name"]: c for c in meta["configs"]}
    assert set(configs) == {"pointclouds", "states", "pairs", "furniture"}  # no views yet
    assert configs["pointclouds"]["default"] is True
    assert configs["pointclouds"]["data_files"] == [
        {"split": "train", "path": "pointclouds/train-*.parquet"},
        {"split": "test", "path": "pointclouds/test-*.parquet"},
    ]
    for section in [
        "Motivation",
        "Composition",
        "Collection process",
        "Preprocessing",
        "Uses",
        "Distribution",
        "Maintenance",
    ]:
        assert re.search(rf"^## {section}$", body, re.M), section
    # real counts, furniture, notes and the camera protocol are filled in
    assert "| **total** | 2 | 5 | 0 | 6 |" in body
    assert "| misassembled | 1 |" in body and "| wrong end | 1 |" in body
    assert "| `table_boxes_0002` | table | test | 2 | 2 |" in body
    assert "Table 4.2" in body and "27.94 deg" in body
    assert "`phi`" in body and "``phi``" not in body  # reST literals became code spans
    assert "$" not in body.replace("${", "")  # no placeholder left
    assert card.render(info) == text  # deterministic


def test_huggingface_card_data_parses_it():
    hub = pytest.importorskip("huggingface_hub")
    data = hub.DatasetCard(card.render(dataset_info())).data
    assert data.license == "mit" and data.pretty_name == "assembly2d"
    assert [c["config_name"] for c in data.configs][0] == "pointclouds"


def test_datasets_loads_the_configs_of_the_card(tmp_path, monkeypatch):
    datasets = pytest.importorskip("datasets")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    write_mini_dataset(tmp_path / "ds", make_boxes())
    card.write_card(dataset_info(), tmp_path / "ds" / "README.md")
    cache = str(tmp_path / "cache")
    clouds = datasets.load_dataset(str(tmp_path / "ds"), "pointclouds", cache_dir=cache)
    assert set(clouds) == {"train", "test"} and clouds["train"].num_rows == 3
    assert len(clouds["test"][0]["points"]) == 2048
    states = datasets.load_dataset(str(tmp_path / "ds"), "states", cache_dir=cache)
    assert set(states) == {"train", "test"}  # the splits of the build, not all in "train"
    assert states["train"].num_rows == 3 and set(states["train"]["split"]) == {"train"}
    assert states["test"].num_rows == 1 and set(states["test"]["split"]) == {"test"}


def test_missing_keys_and_bad_templates_are_clear_errors(tmp_path):
    info = dataset_info()
    del info["splits"], info["counts"]
    with pytest.raises(DatasetError, match="lacks splits, counts"):
        card.render(info)
    bad = tmp_path / "card.md"
    bad.write_text("---\n${front_matter}---\n${no_such_thing}\n")
    with pytest.raises(DatasetError, match="no_such_thing"):
        card.render(dataset_info(), bad)


def test_to_yaml_round_trips_through_a_yaml_parser():
    doc = {"a": "x: y", "b": ["1", 2, True, None, [3]], "c": [{"d": "#e", "f": []}], "g": {}}
    assert yaml.safe_load(card.to_yaml(doc)) == doc
