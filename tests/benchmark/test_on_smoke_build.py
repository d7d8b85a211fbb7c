"""The harness end to end on a real (smoke) build of version 1, not the synthetic fixture."""

from __future__ import annotations

import csv
import io
import json

import pandas as pd

from benchmark.cli import main
from builder import schema


def test_evaluate_and_leaderboard_on_real_build(smoke_dataset, tmp_path, capsys):
    results = tmp_path / "results"
    code = main(
        [
            "evaluate",
            "--data",
            str(smoke_dataset),
            "--baselines",
            "random,constant,bias-probe,silhouette",
            "--budget",
            "smoke",
            "--results",
            str(results),
            "--save-predictions",
        ]
    )
    assert code == 0, capsys.readouterr().err
    files = sorted(p.name for p in results.glob("*.json"))
    assert "conformity__silhouette__seed0.json" in files
    rec = json.loads((results / "conformity__random__seed0.json").read_text())
    assert rec["dataset"]["version"] == "1.4.0+smoke"
    for key in ("accuracy", "balanced_accuracy", "auroc", "average_precision", "f1"):
        assert 0.0 <= rec["metrics"][key]["value"] <= 1.0
    # an outside model that is the random baseline scores exactly like it
    preds = results / "predictions" / "conformity__random__seed0.csv"
    assert (
        main(
            [
                "score",
                "--task",
                "conformity",
                "--predictions",
                str(preds),
                "--data",
                str(smoke_dataset),
                "--results",
                str(tmp_path / "outside"),
                "--name",
                "outside-random",
                "--budget",
                "smoke",
            ]
        )
        == 0
    )
    outside = json.loads(next((tmp_path / "outside").glob("*.json")).read_text())
    assert outside["metrics"]["auroc"] == rec["metrics"]["auroc"]
    capsys.readouterr()
    assert main(["leaderboard", "--format", "csv", "--results", str(results)]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert {r["baseline"] for r in rows} >= {"random", "silhouette"}


def test_pairs_cover_the_test_split(smoke_dataset):
    pairs = schema.read_table(smoke_dataset, "pairs").to_pandas()
    test = pairs[pairs.split == "test"]
    assert len(test) > 0 and test.label.mean() == 0.5


def test_render_compare_is_a_privileged_ceiling(smoke_dataset, tmp_path, capsys):
    results = tmp_path / "results"
    code = main(["evaluate", "--data", str(smoke_dataset), "--tasks", "conformity",
                 "--baselines", "render-compare", "--budget", "smoke", "--results", str(results),
                 "--save-predictions"])
    assert code == 0, capsys.readouterr().err
    rec = json.loads((results / "conformity__render-compare__seed0.json").read_text())
    assert rec["privileged"] is True
    preds = pd.read_csv(results / "predictions" / "conformity__render-compare__seed0.csv")
    pairs = schema.read_table(smoke_dataset, "pairs").to_pandas().set_index("pair_id")
    label = pairs.loc[preds.pair_id, "label"].to_numpy()
    # a positive's own drawing is among the redrawn azimuths: its best line F1 is ~1
    assert preds.score[label == 1].min() > 0.99
    # a subtle negative differs in its lines at the pair's azimuth (F1 <= 0.9 there)
    if rec["tiers"]["subtle"] is not None:
        assert rec["tiers"]["subtle"]["metrics"]["auroc"]["value"] > 0.9
