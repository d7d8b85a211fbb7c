import json

from benchmark.cli import main


def test_evaluate_default_data_and_names(synthetic_base, tmp_path, monkeypatch, capsys):
    (tmp_path / "data").symlink_to(synthetic_base, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    code = main(["evaluate", "--tasks", "conformity", "--baselines", "constant,random",
                 "--seeds", "0,3", "--budget", "smoke", "--device", "cpu",
                 "--save-predictions"])
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "results").glob("*.json"))
    assert names == ["conformity__constant__seed0.json", "conformity__constant__seed3.json",
                     "conformity__random__seed0.json", "conformity__random__seed3.json"]
    preds = sorted(p.name for p in (tmp_path / "results/predictions").iterdir())
    assert preds == [n.replace(".json", ".csv") for n in names]
    rec = json.loads((tmp_path / "results/conformity__random__seed3.json").read_text())
    assert rec["dataset"]["path"].endswith("assembly2d/1.0.0")
    assert "4 result(s)" in capsys.readouterr().out


def test_errors_are_one_line(synthetic_root, tmp_path, capsys):
    code = main(["evaluate", "--data", str(synthetic_root), "--baselines", "silhuette",
                 "--results", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "did you mean 'silhouette'" in err and len(err.splitlines()) == 1
    assert main(["evaluate", "--data", str(tmp_path / "nothing")]) == 2
    assert "no dataset_info.json" in capsys.readouterr().err
    assert main(["evaluate", "--data", str(synthetic_root), "--seeds", "a,b"]) == 2
    assert "--seeds" in capsys.readouterr().err
    monkeypatch_cwd = tmp_path / "empty"
    monkeypatch_cwd.mkdir()
    assert main(["leaderboard", "--results", str(monkeypatch_cwd)]) == 2
    assert "no result files" in capsys.readouterr().err
    assert main(["score", "--task", "conformity", "--predictions", "x.csv",
                 "--data", str(synthetic_root), "--name", "Bad__Name"]) == 2


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("conformity", "conformity-thesis", "random", "constant", "bias-probe",
                 "silhouette"):
        assert name in out


def test_version_and_examples_in_help(capsys):
    import pytest

    from builder.cli_common import package_version

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    want = f"python -m benchmark (assembly2d) {package_version()}"
    assert capsys.readouterr().out.strip() == want
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "\nexamples:\n  python -m benchmark evaluate --budget smoke" in out
    assert "-q, --quiet" in out and "-v, --verbose" in out


def test_quiet_hides_diagnostics_but_not_results(synthetic_root, tmp_path, capsys):
    import pandas as pd

    pairs = pd.read_parquet(synthetic_root / "tables" / "pairs.parquet")
    test = pairs[pairs.split == "test"]
    preds = tmp_path / "preds.csv"
    preds.write_text("pair_id,score\n" + "".join(f"{p},0.5\n" for p in test.pair_id))
    argv = ["score", "--task", "conformity", "--predictions", str(preds), "--data",
            str(synthetic_root), "--budget", "smoke", "--results", str(tmp_path / "r")]
    assert main(argv) == 0
    io = capsys.readouterr()
    assert "wrote " in io.err and json.loads(io.out)["task"] == "conformity"
    assert main(["-q", *argv]) == 0
    io = capsys.readouterr()
    assert io.err == "" and json.loads(io.out)["task"] == "conformity"  # the result stays
    assert main(["-v", *argv]) == 0
    assert "INFO: wrote " in capsys.readouterr().err


def test_training_line_names_peak_memory_only_where_a_baseline_measured_it():
    from benchmark.cli import _training_line

    rec = {"timings": {"train_pairs_per_s": 812.34}, "budget": {"device": "cpu"},
           "training": {"throughput": {"train_pairs": 4000}, "peak_rss_mb": 6800.4}}
    assert _training_line(rec) == ("    training: 812.3 pairs/s on cpu, 4000 pairs, "
                                   "peak RSS 6800 MiB")
    del rec["training"]["peak_rss_mb"]
    assert _training_line(rec) == "    training: 812.3 pairs/s on cpu, 4000 pairs"
    assert _training_line({"timings": {}, "budget": {"device": "cpu"}}) is None
