import json
import os
import stat

import pytest

from benchmark import results, runner
from benchmark.budget import get_budget
from benchmark.data import BenchmarkData
from benchmark.metrics import METRICS


@pytest.fixture(scope="module")
def record_and_dir(synthetic_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    rec = runner.run_one(BenchmarkData(synthetic_root), "conformity", "bias-probe", 1,
                         get_budget("smoke"), "cpu", results_dir=out)
    return rec, out


def test_file_and_schema(record_and_dir, synthetic_root):
    rec, out = record_and_dir
    path = out / "conformity__bias-probe__seed1.json"
    assert [p.name for p in out.iterdir()] == [path.name]  # no temp files left
    assert stat.S_IMODE(os.stat(path).st_mode) & 0o044  # readable like a normal file
    on_disk = json.loads(path.read_text())
    assert on_disk == rec
    info = json.loads((synthetic_root / "dataset_info.json").read_text())
    assert rec["schema_version"] == results.SCHEMA_VERSION == 1
    assert (rec["task"], rec["baseline"], rec["seed"], rec["split"]) == (
        "conformity", "bias-probe", 1, "test")
    assert {k: rec["dataset"][k] for k in ("name", "version", "fingerprint")} == {
        k: info[k] for k in ("name", "version", "fingerprint")}
    assert rec["budget"]["name"] == "smoke" and rec["budget"]["device"] == "cpu"
    assert rec["budget"]["max_train_pairs"] == 2000 and rec["n_train_pairs"] > 0
    # bias-probe trains: its shuffled-drawing ablation is timed apart (not in total_s)
    assert set(rec["timings"]) == {"load_s", "fit_s", "predict_s", "metrics_s", "total_s",
                                   "ablation_s"}
    assert rec["code_version"] and rec["hardware"]["cpu"] and rec["hardware"]["device"] == "cpu"
    for tier in (rec["metrics"], rec["hard"]["metrics"]):
        for k in METRICS:
            assert set(tier[k]) == {"value", "ci95"} and len(tier[k]["ci95"]) == 2
        assert len(tier["confusion_matrix"]) == 2
    assert set(rec["per_class"]) == {"bookcase", "chair", "table"}
    assert set(rec["per_kind"]) == {"incomplete", "misassembled", "other_furniture"}
    assert set(rec["hard"]) == {"metrics", "per_class", "per_kind", "per_family"}
    assert set(rec["tiers"]) == {"subtle", "ambiguous"} and rec["privileged"] is False
    sub = rec["tiers"]["subtle"]
    assert set(sub) == set(rec["hard"]) and sub["metrics"]["n_negative"] > 0
    assert sub["metrics"]["n_positive"] == sub["metrics"]["n_negative"]
    assert rec["samples"] and {"pair_id", "score", "label"} <= set(rec["samples"][0])
    assert results.load_results(out) == [rec]


def test_load_refuses_bad_files(record_and_dir, tmp_path):
    rec, _ = record_and_dir
    with pytest.raises(results.ResultsError, match="no results folder"):
        results.load_results(tmp_path / "none")
    with pytest.raises(results.ResultsError, match="no result files"):
        results.load_results(tmp_path)
    bad = dict(rec, schema_version=99)
    (tmp_path / "conformity__bias-probe__seed1.json").write_text(json.dumps(bad))
    with pytest.raises(results.ResultsError, match="schema_version 99"):
        results.load_results(tmp_path)
    (tmp_path / "conformity__bias-probe__seed1.json").write_text(json.dumps(dict(rec, seed=4)))
    with pytest.raises(results.ResultsError, match="does not match"):
        results.load_results(tmp_path)
    (tmp_path / "conformity__bias-probe__seed1.json").write_text("{")
    with pytest.raises(results.ResultsError, match="unreadable"):
        results.load_results(tmp_path)


def test_a_malformed_result_is_refused_naming_the_file_and_the_json_path(
    record_and_dir, tmp_path
):
    rec, _ = record_and_dir
    path = tmp_path / "conformity__bias-probe__seed1.json"
    broken = json.loads(json.dumps(rec))
    broken["per_class"]["chair"]["auroc"]["ci95"] = "wide"
    path.write_text(json.dumps(broken))
    with pytest.raises(results.ResultsError) as err:
        results.load_results(tmp_path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: $.per_class.chair.auroc.ci95: ")
    missing = {k: v for k, v in rec.items() if k != "hard"}
    with pytest.raises(results.ResultsError, match=r"^<new>: \$: 'hard' is a required property$"):
        results.validate(missing, "<new>")
    with pytest.raises(results.ResultsError, match=r"\$\.seed: -1 is less than the minimum"):
        results.write_result(dict(rec, seed=-1), tmp_path / "out")
    assert not (tmp_path / "out").exists()  # refused before anything is written
    assembly = dict(rec, task_kind="assembly")  # an assembly record needs episodes
    with pytest.raises(results.ResultsError, match=r"\$: 'per_furniture' is a required"):
        results.validate(assembly, "<new>")


def test_the_schema_is_package_data_and_a_valid_draft_2020_12_schema(record_and_dir):
    import jsonschema

    doc = results.schema()
    assert doc["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(doc)
    jsonschema.Draft202012Validator(doc).validate(record_and_dir[0])


def test_deterministic_metrics(record_and_dir, synthetic_root, tmp_path):
    rec, _ = record_and_dir
    again = runner.run_one(BenchmarkData(synthetic_root), "conformity", "bias-probe", 1,
                           get_budget("smoke"), "cpu", results_dir=None)
    for key in ("metrics", "per_class", "per_kind", "hard", "curves", "samples"):
        assert again[key] == rec[key]


def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    p = results.atomic_write(tmp_path / "a.json", "old")

    def boom(*a):
        raise OSError("disk full")

    monkeypatch.setattr(results.os, "replace", boom)
    with pytest.raises(OSError):
        results.atomic_write(p, "new")
    assert p.read_text() == "old" and [x.name for x in tmp_path.iterdir()] == ["a.json"]
