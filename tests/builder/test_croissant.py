import json

import numpy as np
import pytest

from builder import croissant
from builder.errors import DatasetError
from tests.builder.conftest import dataset_info, make_boxes, write_mini_dataset


@pytest.fixture
def mini(tmp_path):
    root = tmp_path / "ds"
    return root, write_mini_dataset(root, make_boxes())


def test_croissant_lists_tables_with_hashes_and_typed_fields(mini):
    root, files = mini
    doc = croissant.croissant_json(dataset_info(), files)
    assert doc["conformsTo"] == "http://mlcommons.org/croissant/1.1"
    assert doc["datePublished"] == "2025-06-01" and doc["version"] == "1.0.0"  # frozen date
    objects = {d["@id"]: d for d in doc["distribution"]}
    for split in ("train", "validation", "test"):
        path = f"tables/states/{split}.parquet"
        assert objects[path]["sha256"] == files[path]
    assert objects["states-files"]["includes"] == "tables/states/*.parquet"
    assert objects["pointcloud-shards"]["includes"] == "pointclouds/*.parquet"
    sets = {r["@id"]: r for r in doc["recordSet"]}
    assert set(sets) == {"furniture", "states", "pairs", "pointclouds"}  # no views table here
    fields = {f["name"]: f for f in sets["states"]["field"]}
    assert fields["label"]["dataType"] == "sc:Integer"
    assert fields["placed"]["isArray"] is True and fields["placed"]["arrayShape"] == "-1"
    assert fields["error_families"]["dataType"] == "sc:Text" and "isArray" not in fields["label"]
    clouds = {f["name"]: f for f in sets["pointclouds"]["field"]}
    for name in ("points", "normals"):
        assert clouds[name]["isArray"] is True and clouds[name]["arrayShape"] == "2048,3"
        assert clouds[name]["dataType"] == "sc:Float"
    assert {f["name"]: f["dataType"] for f in sets["pairs"]["field"]}["hard"] == "sc:Boolean"
    text = croissant.dumps(doc)
    assert text == croissant.dumps(
        croissant.croissant_json(dataset_info(), dict(reversed(files.items())))
    )
    assert json.loads(text) == doc


def test_required_and_responsible_ai_fields(mini):
    from builder import card

    _, files = mini
    info = dataset_info()
    doc = croissant.croissant_json(info, files)
    assert doc["creator"]["name"] and doc["creator"]["@type"] == "sc:Organization"
    assert doc["url"].startswith("https://")
    assert doc["citeAs"].startswith("@misc{assembly2d_1_0_0,") and "year = {2025}" in doc["citeAs"]
    assert doc["isBasedOn"] == ["https://github.com/clvrai/furniture"]
    # the RAI fields say what the card's Datasheets sections say
    passages = card.datasheet_fields(card.render(info))
    for key in (
        "dataCollection",
        "dataPreprocessingProtocol",
        "dataAnnotationProtocol",
        "dataUseCases",
        "dataLimitations",
        "dataBiases",
        "personalSensitiveInformation",
        "dataReleaseMaintenancePlan",
        "machineAnnotationTools",
    ):
        assert doc[f"rai:{key}"] == passages[key] and len(passages[key]) > 80, key
    assert "hard tier" in doc["rai:dataBiases"]
    assert doc["rai:personalSensitiveInformation"].find("No:") > 0
    # file paths are no sources: a procedural-only dataset is based on nothing external
    info["sources"] = [{"name": "generator", "url": "builder/procedural.py", "license": "MIT"}]
    assert croissant.croissant_json(info, files)["isBasedOn"] == []


def test_mlcroissant_validates_and_reads_records(mini):
    mlc = pytest.importorskip("mlcroissant")
    root, files = mini
    path = croissant.write_croissant(dataset_info(), files, root / "croissant.json")
    from_dict = mlc.Dataset(jsonld=croissant.croissant_json(dataset_info(), files))
    ds = mlc.Dataset(jsonld=str(path))
    for d in (from_dict, ds):  # valid, with no warning at all
        assert not d.metadata.ctx.issues.errors and not d.metadata.ctx.issues.warnings
    assert ds.metadata.ctx.is_v1_1()
    assert ds.metadata.url == croissant.croissant_json(dataset_info(), files)["url"]
    assert ds.metadata.data_biases and ds.metadata.data_collection
    states = list(ds.records("states"))
    assert len(states) == 4 and {r["states/kind"] for r in states} == {
        b"complete",
        b"incomplete",
        b"misassembled",
    }
    clouds = list(ds.records("pointclouds"))
    assert len(clouds) == 4 and np.asarray(clouds[0]["pointclouds/points"]).shape == (2048, 3)


def test_mlcroissant_rejects_a_file_without_hash(mini):
    mlc = pytest.importorskip("mlcroissant")
    _, files = mini
    doc = croissant.croissant_json(dataset_info(), files)
    del doc["distribution"][0]["sha256"]
    with pytest.raises(mlc.ValidationError):
        mlc.Dataset(jsonld=doc)


def test_missing_info_is_a_clear_error():
    with pytest.raises(DatasetError, match="lacks version, release_date"):
        croissant.croissant_json({"name": "x", "license": "mit"}, {})


def test_document_shares_nothing_with_module_state():
    """mlcroissant may mutate what it validates: later documents must not change."""
    from builder import croissant

    info, files = dataset_info(), {"tables/states/train.parquet": "0" * 64}
    first = croissant.dumps(croissant.croissant_json(info, files))
    doc = croissant.croissant_json(info, files)
    doc["@context"]["extra"] = "mutated"
    doc["recordSet"].clear()
    assert croissant.dumps(croissant.croissant_json(info, files)) == first
