"""Bad result and predictions files, unknown splits (issue 16 item 6): one clear line."""

from __future__ import annotations

import json
import shutil

import pytest

from benchmark.cli import main
from benchmark.predictions import PredictionsError, read_predictions
from builder.errors import Assembly2DError


@pytest.fixture(scope="module")
def one_result(synthetic_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("hostile-results")
    assert main(["evaluate", "--data", str(synthetic_root), "--baselines", "constant",
                 "--seeds", "0", "--budget", "smoke", "--device", "cpu",
                 "--results", str(out)]) == 0
    return sorted(out.glob("*__constant__seed0.json"))[0]


def _one_line_exit_2(argv, capsys) -> str:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize(
    "edit",
    [
        lambda r: r.__setitem__("metrics", None),
        lambda r: r["metrics"].__setitem__("auroc", "0.9"),
        lambda r: r["metrics"]["auroc"].__setitem__("value", "0.9"),
        lambda r: r["metrics"]["auroc"].__setitem__("ci95", "wide"),
        lambda r: r["hard"].__setitem__("metrics", None),
    ],
    ids=["metrics-null", "metric-string", "value-string", "ci-string", "hard-null"],
)
def test_leaderboard_refuses_malformed_metrics(one_result, tmp_path, capsys, edit):
    d = tmp_path / "results"
    d.mkdir()
    rec = json.loads(one_result.read_text())
    edit(rec)
    (d / one_result.name).write_text(json.dumps(rec))
    line = _one_line_exit_2(["leaderboard", "--results", str(d)], capsys)
    assert one_result.name in line


def test_parquet_predictions_are_an_unknown_format(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "preds.parquet"
    pq.write_table(pa.table({"pair_id": ["a"], "score": [0.5]}), path)
    with pytest.raises(PredictionsError, match="unknown format '.parquet'"):
        read_predictions(path)
    # a binary file behind a .csv name is "not text", not a decoding traceback
    shutil.copy(path, tmp_path / "preds.csv")
    with pytest.raises(PredictionsError, match="preds.csv.*not a text"):
        read_predictions(tmp_path / "preds.csv")


def test_csv_with_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "preds.csv"
    path.write_bytes("pair_id,score\r\np1,0.25\r\n".encode("utf-8-sig"))
    assert read_predictions(path) == [(2, "p1", "0.25")]


def test_unknown_split_names_the_valid_ones(tmp_path):
    from builder.data import PairsDataset, StatesDataset

    for cls in (PairsDataset, StatesDataset):
        with pytest.raises(Assembly2DError, match="'nope'.*test.*train.*val"):
            cls(tmp_path, split="nope")
