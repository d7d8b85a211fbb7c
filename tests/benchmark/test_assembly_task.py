"""The assembly tasks in the harness: results, leaderboard, command line."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np
import pytest

from benchmark import assembly_tasks, leaderboard
from benchmark.budget import get_budget
from benchmark.cli import main
from benchmark.interfaces import Policy
from benchmark.results import load_results, validate

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets" / "ikea-furniture"
ASSETS = Path(os.environ.get("ASSEMBLY2D_ASSETS") or SHARED)
pytestmark = pytest.mark.skipif(
    not (ASSETS / "chair_ivar_0668.xml").is_file(),
    reason=f"IKEA assets not found at {ASSETS} (set ASSEMBLY2D_ASSETS)",
)

SMOKE = get_budget("smoke")
SMALL = ["chair_bernhard_0146", "table_lack_0825"]


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    out = tmp_path_factory.mktemp("asm-results")
    recs = [assembly_tasks.run_one("assembly-thesis", p, 0, SMOKE, "cpu",
                                   assets=ASSETS,
                             furniture=SMALL, episodes=4, results_dir=out)
            for p in ("random-policy", "greedy-oracle3d")]
    return out, recs


def test_records_follow_the_results_schema(records):
    out, (rnd, greedy) = records
    for r in (rnd, greedy):
        validate(r, "test")
        assert r["task_kind"] == "assembly" and r["split"] == "custom"
        assert r["dataset"]["furniture"] == SMALL
        assert r["metrics"]["n_episodes"] == 8 and r["metrics"]["n_furniture"] == 2
        assert set(r["per_furniture"]) == set(SMALL) and set(r["per_class"]) == {"chair", "table"}
        lo, hi = r["metrics"]["success_rate"]["ci95"]
        assert lo <= r["metrics"]["success_rate"]["value"] <= hi
    assert greedy["metrics"]["success_rate"]["value"] == 1.0
    assert greedy["metrics"]["correct_connection_rate"]["value"] == 1.0
    assert rnd["metrics"]["success_rate"]["value"] < 1.0
    assert rnd["dataset"]["fingerprint"] == greedy["dataset"]["fingerprint"]
    assert len(load_results(out)) == 2


def test_same_seed_same_result(records):
    _, (rnd, _) = records
    again = assembly_tasks.run_one("assembly-thesis", "random-policy", 0, SMOKE, "cpu",
                                   assets=ASSETS,
                             furniture=SMALL, episodes=4, results_dir=None)
    assert again["episodes"] == rnd["episodes"]
    other = assembly_tasks.run_one("assembly-thesis", "random-policy", 1, SMOKE, "cpu",
                                   assets=ASSETS,
                             furniture=SMALL, episodes=4, results_dir=None)
    assert other["episodes"] != rnd["episodes"]


def test_leaderboard_formats(records):
    out, _ = records
    recs = load_results(out)
    md = leaderboard.render("md", recs)
    assert "## assembly-thesis — custom split, 2 furniture" in md
    rows = [line for line in md.splitlines() if line.startswith("| greedy") or
            line.startswith("| random")]
    assert rows[0].startswith("| greedy-oracle3d | 1 | 1.000")  # sorted by success
    table = list(csv.DictReader(io.StringIO(leaderboard.render("csv", recs))))
    assert {r["baseline"] for r in table} == {"random-policy", "greedy-oracle3d"}
    assert all(r["tier"] == "all" and r["auroc_mean"] == "" for r in table)
    assert float(next(r for r in table if r["baseline"] == "greedy-oracle3d")[
        "success_rate_mean"]) == 1.0
    assert r"\begin{tabular}{lrrrrr}" in leaderboard.render("latex", recs)
    page = leaderboard.render("html", recs)
    assert "Success rate per furniture" in page and "chair_bernhard_0146" in page


def test_cli_evaluate_and_record(tmp_path, capsys):
    code = main(["evaluate", "--tasks", "assembly-thesis", "--baselines",
                 "random-policy,silhouette", "--furniture", "chair_bernhard_0146",
                 "--episodes", "2", "--budget", "smoke", "--assets", str(ASSETS),
                 "--results", str(tmp_path), "--record", str(tmp_path / "mcap"), "--seeds", "3"])
    assert code == 0
    names = [p.name for p in tmp_path.glob("*.json")]
    assert names == ["assembly-thesis__random-policy__seed3.json"]
    mcaps = list((tmp_path / "mcap").rglob("*.mcap"))
    assert [p.name for p in mcaps] == ["chair_bernhard_0146__ep000.mcap"]
    rec = json.loads((tmp_path / "assembly-thesis__random-policy__seed3.json").read_text())
    assert rec["budget"]["episodes"] == 2
    assert "1 result(s)" in capsys.readouterr().out


def test_cli_refuses_mismatched_kinds(tmp_path, capsys):
    code = main(["evaluate", "--tasks", "assembly", "--baselines", "silhouette",
                 "--assets", str(ASSETS), "--results", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "no baseline fits the tasks" in err and len(err.splitlines()) == 1


def test_bench_env_command(capsys):
    code = main(["bench-env", "--furniture", "chair_bernhard_0146", "--episodes", "2",
                 "--n-points", "64", "--assets", str(ASSETS), "--json"])
    assert code == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    row = figures["env_per_furniture"]["chair_bernhard_0146"]
    assert row["steps"] == 4 and row["actions"] == 26 and figures["env_step_ms_median"] > 0



def test_bench_env_learned2d_reward_options(capsys):
    code = main(["bench-env", "--furniture", "chair_bernhard_0146", "--episodes", "2",
                 "--n-points", "64", "--assets", str(ASSETS), "--json", "--reward", "learned2d",
                 "--reward-model", "random", "--reward-option", "unknown=1"])
    assert code == 2 and "takes no option 'unknown'" in capsys.readouterr().err
    code = main(["bench-env", "--furniture", "chair_bernhard_0146", "--episodes", "2",
                 "--n-points", "64", "--assets", str(ASSETS), "--json", "--reward", "learned2d",
                 "--reward-model", "random"])
    assert code == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert figures["env_reward_kwargs"] == {"model": "random"}
    code = main(["bench-env", "--furniture", "chair_bernhard_0146", "--episodes", "1",
                 "--n-points", "64", "--assets", str(ASSETS), "--json", "--reward", "learned2d",
                 "--reward-model", "random", "--reward-points", "256",
                 "--reward-potential", "logit", "--reward-view", "goal",
                 "--reward-score-floor", "1e-12"])
    assert code == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # the reward's own cloud size; the observation keeps --n-points
    assert figures["env_reward_kwargs"] == {"model": "random", "n_points": 256,
                                            "potential": "logit", "view": "goal",
                                            "score_floor": 1e-12}
    assert figures["env_n_points"] == 64
    for option in (["--reward-checkpoint", "x.pt"], ["--reward-points", "512"],
                   ["--reward-view", "goal"], ["--reward-score-floor", "1e-300"],
                   ["--reward-seed", "1"]):
        code = main(["bench-env", "--furniture", "chair_bernhard_0146", "--episodes", "1",
                     "--assets", str(ASSETS), *option])
        assert code == 2 and "apply to --reward learned2d" in capsys.readouterr().err, option


@pytest.mark.slow
def test_ppo_smoke_trains_and_acts(tmp_path, capsys, monkeypatch):
    # nothing outside the results: SB3's default logger makes a folder in the temp dir
    # on every learn()
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(scratch))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    rec = assembly_tasks.run_one("assembly-thesis", "ppo-oracle3d", 0, SMOKE, "cpu", assets=ASSETS,
                           furniture=["chair_bernhard_0146"], episodes=2, results_dir=tmp_path)
    validate(rec, "ppo")
    cfg = rec["baseline_config"]["per_furniture"]["chair_bernhard_0146"]
    assert cfg["training"]["timesteps"] == 1024 and cfg["training"]["episodes"] > 100
    assert rec["metrics"]["invalid_rate"]["value"] == 0.0  # the mask reaches the policy
    assert rec["timings"]["fit_s"] > 0
    assert not list(scratch.glob("SB3-*"))  # (torch may keep its compile cache there)
    # the trained policy is saved under the results; --checkpoint reloads it, no training
    saved = tmp_path / "models" / "assembly-thesis__ppo-oracle3d__seed0" / "chair_bernhard_0146.zip"
    assert cfg["checkpoint"] == saved.relative_to(tmp_path).as_posix() and saved.is_file()
    again = tmp_path / "again"
    code = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "ppo-oracle3d",
                 "--budget", "smoke", "--device", "cpu", "--assets", str(ASSETS),
                 "--furniture", "chair_bernhard_0146", "--episodes", "2",
                 "--results", str(again), "--checkpoint", str(saved.parent)])
    assert code == 0
    (loaded,) = load_results(again)
    assert loaded["timings"]["fit_s"] == 0.0
    assert loaded["episodes"] == rec["episodes"]  # the same policy acts the same
    lcfg = loaded["baseline_config"]["per_furniture"]["chair_bernhard_0146"]
    assert lcfg["training"] == {"checkpoint": str(saved)}
    assert not (again / "models").exists()  # a loaded policy is not saved again
    # a policy of another furniture has other spaces: refused in one line, nothing written
    code = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "ppo-oracle3d",
                 "--budget", "smoke", "--device", "cpu", "--assets", str(ASSETS),
                 "--furniture", "table_lack_0825", "--episodes", "1",
                 "--results", str(tmp_path / "other"), "--checkpoint", str(saved)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"error: ppo-oracle3d: checkpoint {saved}: ") and "spaces" in err
    assert not (tmp_path / "other").exists()


def test_ppo_checkpoint_folder_without_the_furniture_is_refused(tmp_path, capsys):
    pytest.importorskip("sb3_contrib")
    missing = tmp_path / "models"
    missing.mkdir()
    code = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "ppo-oracle3d",
                 "--budget", "smoke", "--device", "cpu", "--assets", str(ASSETS),
                 "--furniture", "chair_bernhard_0146", "--episodes", "1",
                 "--results", str(tmp_path / "r"), "--checkpoint", str(missing)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "no chair_bernhard_0146.zip" in err and str(missing) in err


def test_ppo_options_set_training_steps_entropy_and_discount(tmp_path, capsys):
    pytest.importorskip("sb3_contrib")
    out = tmp_path / "r"
    code = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "ppo-oracle3d",
                 "--budget", "smoke", "--device", "cpu", "--assets", str(ASSETS),
                 "--furniture", "chair_bernhard_0146", "--episodes", "1", "--results", str(out),
                 "--option", "timesteps=256", "--option", "ent_coef=0.05",
                 "--option", "gamma=0.5"])
    assert code == 0
    # off a terminal (as here) training logs its progress: one rollout of 512 steps
    err = capsys.readouterr().err
    assert "ppo-oracle3d on chair_bernhard_0146: 512/256 steps, " in err, err
    (rec,) = load_results(out)
    cfg = rec["baseline_config"]["per_furniture"]["chair_bernhard_0146"]
    assert cfg["training"]["timesteps"] == 256 and cfg["timesteps"] == 256
    assert cfg["ent_coef"] == 0.05 and cfg["gamma"] == 0.5
    for bad in ("timesteps=0", "timesteps=1e4", "ent_coef=-1", "ent_coef=nan", "ent_coef=x",
                "gamma=1.5", "gamma=-0.1"):
        code = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "ppo-oracle3d",
                     "--budget", "smoke", "--device", "cpu", "--assets", str(ASSETS),
                     "--furniture", "chair_bernhard_0146", "--episodes", "1",
                     "--results", str(tmp_path / "bad"), "--option", bad])
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert code == 2 and err.startswith(f"error: ppo-oracle3d: {bad.split('=')[0]}="), err
    assert not (tmp_path / "bad").exists()


def test_a_policy_whose_constructor_takes_no_options_still_runs(monkeypatch):
    """Options reach a policy only when given: a plugin written before them keeps working."""
    class Old(Policy):
        name = "old-policy"

        def __init__(self, *, seed=0, budget=None, device="cpu"):
            super().__init__(seed=seed, budget=budget, device=device)

        def act(self, env, obs, info):
            return int(np.flatnonzero(info["action_mask"])[0])

    monkeypatch.setattr(assembly_tasks, "get_baseline", lambda name: Old)
    rec = assembly_tasks.run_one("assembly-thesis", "old-policy", 0, SMOKE, "cpu",
                                 assets=ASSETS, furniture=["chair_bernhard_0146"], episodes=1,
                                 results_dir=None, options={"ent_coef": "0.05"})
    assert len(rec["episodes"]) == 1
