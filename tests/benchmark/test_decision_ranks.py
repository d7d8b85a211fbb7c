"""Ranking the right attaches of correct assemblies (``benchmark.decision_ranks``)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from benchmark.cli import main
from benchmark.decision_ranks import rank_decisions, rank_finals, rank_step, summarize
from benchmark.envs import AssembleEnv, load

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets" / "ikea-furniture"
ASSETS = Path(os.environ.get("ASSEMBLY2D_ASSETS") or SHARED)
needs_assets = pytest.mark.skipif(
    not (ASSETS / "chair_ivar_0668.xml").is_file(),
    reason=f"IKEA assets not found at {ASSETS} (set ASSEMBLY2D_ASSETS)",
)


def test_rank_step_counts_wrong_attaches_above_the_best_right_one():
    right = np.array([False, True, False, True])
    won = rank_step(np.array([0.1, 0.9, 0.3, 0.2]), right)
    assert won == {"win": 1.0, "rank": 1, "margin": pytest.approx(0.6), "n_valid": 4,
                   "n_right": 2}
    lost = rank_step(np.array([0.8, 0.5, 0.7, 0.2]), right)
    assert (lost["win"], lost["rank"], lost["margin"]) == (0.0, 3, pytest.approx(-0.3))
    tied = rank_step(np.array([0.5, 0.5, 0.1, 0.5]), right)  # greedy draws among 3 ties
    assert tied["win"] == pytest.approx(2 / 3) and tied["rank"] == 1
    alone = rank_step(np.array([0.2]), np.array([True]))
    assert alone["win"] == 1.0 and alone["margin"] == float("inf")
    with pytest.raises(ValueError, match="at least one right"):
        rank_step(np.array([0.1, 0.2]), np.array([False, False]))


def test_a_walk_that_meets_a_dead_end_is_lost_even_with_every_decision_won():
    won = {"win": 1.0, "rank": 1, "margin": 0.5, "n_valid": 3, "n_right": 1}
    half = {**won, "win": 0.5}
    fig = summarize([won, won, half], [([won, won], False), ([half], True)])
    assert fig["decisions"] == 3 and fig["win_rate"] == round(2.5 / 3, 4)
    assert fig["episodes_won"] == 0.0 and fig["greedy_success_expected"] == 0.25
    assert summarize([won], [([won], True)])["episodes_won"] == 1.0


@needs_assets
def test_correct_actions_are_the_attaches_that_keep_the_assembly_correct():
    env = AssembleEnv(load("chair_bernhard_0146", ASSETS), n_points=64, goal_size=64)
    env.reset(seed=0)
    valid, right = env.valid_actions(), env.correct_actions()
    assert 0 < len(right) < len(valid) and np.isin(right, valid).all()
    for a in valid:
        env.reset(seed=0)
        info = env.step(int(a))[-1]
        assert info["wrong_connections"] == (0 if a in right else 1), a


@needs_assets
def test_oracle_wins_every_decision_and_silhouette_loses_ivars_last_rail():
    ivar = load("chair_ivar_0668", ASSETS)
    oracle = rank_decisions([ivar], episodes=1, n_points=64)
    assert oracle["all"]["win_rate"] == 1.0 and oracle["all"]["episodes_won"] == 1.0
    # the outline cannot see the last rail turned by 270 degrees (the thesis' failure)
    sil = rank_decisions([ivar], episodes=1, n_points=64, reward="learned2d",
                         reward_kwargs={"model": "silhouette"})
    r = sil["per_furniture"]["chair_ivar_0668"]
    assert r["decisions"] == 4
    assert r["by_step"] == [{"placed": 1, "win_rate": 1.0}, {"placed": 2, "win_rate": 1.0},
                            {"placed": 3, "win_rate": 1.0}, {"placed": 4, "win_rate": 0.0}]
    assert r["episodes_won"] == 0.0 and r["greedy_success_expected"] == 0.0
    assert r["mean_reciprocal_rank"] < 1.0


@needs_assets
def test_rank_decisions_command(capsys):
    code = main(["rank-decisions", "--furniture", "chair_bernhard_0146", "--episodes", "2",
                 "--n-points", "64", "--assets", str(ASSETS), "--json"])
    assert code == 0
    out = capsys.readouterr().out.strip().splitlines()
    fig = json.loads(out[-1])
    assert fig["all"]["decisions"] == 4 and fig["all"]["win_rate"] == 1.0
    assert fig["per_furniture"]["chair_bernhard_0146"]["parts"] == 3
    code = main(["rank-decisions", "--furniture", "chair_bernhard_0146", "--assets",
                 str(ASSETS), "--reward-view", "goal"])
    assert code == 2 and "apply to --reward learned2d" in capsys.readouterr().err
    # a reward model of another seed than 0 (its checkpoint records it)
    code = main(["rank-decisions", "--furniture", "chair_bernhard_0146", "--episodes", "1",
                 "--n-points", "64", "--assets", str(ASSETS), "--json", "--reward",
                 "learned2d", "--reward-model", "random", "--reward-seed", "2"])
    assert code == 0
    fig = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert fig["reward_kwargs"] == {"model": "random", "seed": 2}


@needs_assets
def test_rank_finals_puts_the_oracle_first_and_silhouette_below_ivars_turned_rail():
    """The oracle ranks Ivar's right complete state above every complete state gone wrong
    once; silhouette, which cannot see a rail turned by 270 degrees, ranks one above."""
    ivar = [load("chair_ivar_0668", ASSETS)]
    oracle = rank_finals(ivar, wrong_per_step=6)
    r = oracle["per_furniture"]["chair_ivar_0668"]
    assert r["finals"] > 10 and r["above"] == 0.0 and r["rank"] == 1 and r["margin"] > 0
    assert r["median_wrong"] >= 1 and oracle["all"]["first"] == 1.0
    sil = rank_finals(ivar, wrong_per_step=6, reward="learned2d",
                      reward_kwargs={"model": "silhouette"})
    s = sil["per_furniture"]["chair_ivar_0668"]
    assert s["finals"] == r["finals"]  # the same walks: only the ranking differs
    assert s["rank"] >= 2 and s["margin"] < 0 < s["above"] and sil["all"]["first"] == 0.0
    assert rank_finals(ivar, wrong_per_step=6) == oracle  # seeded: the same figures
    with pytest.raises(ValueError, match="wrong_per_step"):
        rank_finals(ivar, wrong_per_step=0)


@needs_assets
def test_rank_finals_command(capsys):
    code = main(["rank-finals", "--furniture", "chair_bernhard_0146", "--wrong-per-step",
                 "3", "--assets", str(ASSETS), "--json"])
    assert code == 0
    out = capsys.readouterr().out.strip().splitlines()
    fig = json.loads(out[-1])
    r = fig["per_furniture"]["chair_bernhard_0146"]
    assert r["parts"] == 3 and r["finals"] >= 1 and r["rank"] == 1
    assert fig["wrong_per_step"] == 3 and fig["reward"] == "oracle3d"
    with pytest.raises(SystemExit) as bad:  # argparse refuses it
        main(["rank-finals", "--furniture", "chair_bernhard_0146", "--assets", str(ASSETS),
              "--wrong-per-step", "0"])
    assert bad.value.code == 2 and "--wrong-per-step" in capsys.readouterr().err


def test_rank_finals_walks_furniture_beyond_the_default_16_parts():
    """Generated furniture can have more parts than the environment's default padding;
    the walk and the scoring are sized to the furniture (procedural: no assets)."""
    big = load("chair_proc_0080", None, 2)  # version 2's seed: 18 parts
    assert big.n_parts > 16
    r = rank_finals([big], wrong_per_step=1)["per_furniture"]["chair_proc_0080"]
    assert r["parts"] == big.n_parts and r["finals"] >= 1 and r["rank"] == 1
