"""The ``redraw2d`` reward: the state redrawn like the goal, its lines against the goal's."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmark import assembly_tasks
from benchmark.budget import get_budget
from benchmark.envs import AssembleEnv, load
from benchmark.rewards import Redraw2D
from builder.errors import ConfigError

FID = "table_proc_0001"  # 4 parts, generated: needs no assets


@pytest.fixture(scope="module")
def table():
    return load(FID)


def _correct_walk(env):
    """Steps a correct assembly to the end; the measures of each state on the way."""
    env.reset(seed=0)
    out = [env.rewarder.measures(env.state)]
    while len(env.state.placed) < env.furniture.n_parts:
        env.step(int(env.correct_actions()[0]))
        out.append(env.rewarder.measures(env.state))
    return out


def test_the_complete_furniture_redraws_the_goal_exactly(table):
    env = AssembleEnv(table, reward="redraw2d", observe=("graph",))
    walk = _correct_walk(env)
    last = walk[-1]
    # the goal's own renderer and camera: the complete state's lines are the goal's lines
    assert last["distance"] == 0.0 and last["recall"] == 1.0 and last["line_pixels"] > 0
    assert env.potential == 1.0  # recall_weight 1 - distance 0
    recalls = [m["recall"] for m in walk]
    assert 0.0 < recalls[0] and recalls == sorted(recalls)  # progress is credited


def test_a_wrong_attach_draws_lines_off_the_goal(table):
    env = AssembleEnv(table, reward="redraw2d", observe=("graph",))
    env.reset(seed=0)
    env.step(int(env.correct_actions()[0]))  # the plate onto the column
    valid = env.valid_actions()
    right = np.isin(valid, env.correct_actions())
    d = np.array([env.rewarder.measures(s)["distance"] for s in env.successors(valid)])
    assert (~right).any() and right.any()
    # the top hides the column's upper part, as in the goal; the base leaves it drawn,
    # yet it strays less than any wrong attach
    assert d[right].min() < 1.0 < d[~right].min()
    assert d[right].max() > 1.0  # occlusion: a right attach can stray too
    rewards = env.peek(valid)
    assert rewards[right].max() > rewards[~right].max()


def test_phi_weighs_recall_against_distance(table):
    goal = AssembleEnv(table, observe=("graph",)).goal
    env = AssembleEnv(table, reward="redraw2d", reward_kwargs={"recall_weight": 3.0},
                      observe=("graph",))
    env.reset(seed=0)
    m = env.rewarder.measures(env.state)
    assert m["distance"] > 0  # the column alone: the part the top hides strays
    assert m["phi"] == pytest.approx(3.0 * m["recall"] - m["distance"])
    cfg = Redraw2D(table, goal=goal, goal_azimuth=45.0).config()
    assert cfg["recall_weight"] == 1.0 and cfg["privileged"] is True


@pytest.mark.parametrize("kwargs, match", [
    ({"recall_weight": -1.0}, "recall_weight"),
    ({"tol": 0.0}, "tol"),
    ({"recall_weight": "much"}, "recall_weight"),
    ({"goal_azimuth": None}, "azimuth"),
    ({"goal": np.zeros((4, 5), np.uint8)}, "square"),
])
def test_bad_options_are_refused(table, kwargs, match):
    goal = AssembleEnv(table, observe=("graph",)).goal
    with pytest.raises(ConfigError, match=match):
        Redraw2D(table, **{"goal": goal, "goal_azimuth": 45.0, **kwargs})


def test_greedy_redraw2d_runs_as_a_policy(tmp_path):
    rec = assembly_tasks.run_one("assembly-thesis", "greedy-redraw2d", 0, get_budget("smoke"),
                                 "cpu", furniture=[FID], episodes=1, results_dir=tmp_path)
    assert rec["env"]["reward"] == "redraw2d" and rec["baseline"] == "greedy-redraw2d"
    assert rec["metrics"]["n_episodes"] == 1 and "success_rate" in rec["metrics"]


def test_rank_decisions_takes_the_redraw2d_reward(capsys):
    from benchmark.cli import main

    code = main(["rank-decisions", "--furniture", FID, "--episodes", "1", "--n-points", "64",
                 "--reward", "redraw2d", "--json"])
    assert code == 0
    fig = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert fig["reward"] == "redraw2d" and fig["all"]["decisions"] == 3
    # the second decision is lost to occlusion: the right plate, which the finished
    # table's top hides, strays farther from the goal's lines than a plate on its other face
    steps = fig["per_furniture"][FID]["by_step"]
    assert [s["win_rate"] for s in steps] == [1.0, 0.0, 1.0]
    code = main(["rank-decisions", "--furniture", FID, "--reward", "redraw2d",
                 "--reward-view", "goal"])
    assert code == 2 and "apply to --reward learned2d" in capsys.readouterr().err
