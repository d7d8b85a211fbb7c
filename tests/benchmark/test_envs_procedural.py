"""The assembly environment on a generated furniture: runs without the IKEA assets."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import benchmark  # noqa: F401 - registers the environment
from benchmark import assembly_tasks
from benchmark.budget import get_budget
from benchmark.envs import ENV_ID, AssembleEnv
from benchmark.results import validate

FID = "table_proc_0001"  # 4 parts, 156 actions


@pytest.fixture(scope="module")
def table():
    from benchmark.envs import load

    return load(FID)


def test_check_env(table):
    env = gym.make(ENV_ID, furniture=table, n_points=64, goal_size=64, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]


def test_greedy_oracle_assembles_and_random_is_seeded(table):
    env = AssembleEnv(table, observe=("graph",))
    obs, info = env.reset(seed=0)
    while True:
        valid = env.valid_actions()
        rewards = env.peek(valid)
        correct = np.array([env._valid[i][3] for i in valid])
        if correct.any() and (~correct).any():
            assert rewards[correct].min() > rewards[~correct].max()
        obs, r, term, trunc, info = env.step(int(valid[np.argmax(rewards)]))
        if term or trunc:
            break
    assert info["success"] and info["correct_connections"] == table.n_parts - 1

    def episode(e, seed):
        rng = np.random.default_rng(seed)
        obs, info = e.reset(seed=seed)
        out = [info["state_id"]]
        while True:
            obs, r, term, trunc, info = e.step(int(rng.choice(e.valid_actions())))
            out.append((info["state_id"], r, obs["nodes"].tobytes()))
            if term or trunc:
                return out

    assert episode(env, 3) == episode(AssembleEnv(table, observe=("graph",)), 3)


def test_harness_without_assets(tmp_path):
    rec = assembly_tasks.run_one("assembly-thesis", "random-policy", 0, get_budget("smoke"), "cpu",
                           furniture=[FID], episodes=2, results_dir=tmp_path)
    validate(rec, "procedural")
    assert rec["dataset"]["furniture"] == [FID] and rec["metrics"]["n_episodes"] == 2


def test_learned2d_with_a_trained_checkpoint(table, synthetic_data, tmp_path):
    """The thesis network as the reward: a smoke-trained ``assemblerl2d`` checkpoint."""
    from benchmark import runner

    runner.run_one(synthetic_data, "conformity", "assemblerl2d", 0, get_budget("smoke"),
                   "cpu", results_dir=tmp_path)
    ckpt = tmp_path / "models" / "conformity__assemblerl2d__seed0" / "model.pt"
    env = AssembleEnv(table, reward="learned2d", observe=("graph",),
                      reward_kwargs={"model": "assemblerl2d", "checkpoint": str(ckpt)})
    env.reset(seed=0)
    rewards = env.peek(env.valid_actions())
    assert 0.0 <= env.potential <= 1.0 and np.isfinite(rewards).all()
    assert env.rewarder.config()["checkpoint"] == str(ckpt)
    again = AssembleEnv(table, reward="learned2d", observe=("graph",),
                        reward_kwargs={"model": "assemblerl2d", "checkpoint": str(ckpt)})
    again.reset(seed=0)
    np.testing.assert_array_equal(again.peek(again.valid_actions()), rewards)


def test_gymnasium_conventions(table):
    """int8 mask that ``Discrete.sample`` takes; goal image (H, W, 1) uint8 (v1)."""
    env = gym.make(ENV_ID, furniture=table, n_points=64, goal_size=64)
    obs, info = env.reset(seed=0)
    mask = env.unwrapped.action_masks()
    assert mask.dtype == np.int8 and info["action_mask"].dtype == np.int8
    space = env.observation_space["goal"]
    assert space.shape == (64, 64, 1) and space.dtype == np.uint8 and space.contains(obs["goal"])
    for k in range(20):
        env.action_space.seed(k)
        a = env.action_space.sample(mask=env.unwrapped.action_masks())
        assert mask[a] == 1
    _, _, _, _, info = env.step(a)
    assert not info["invalid_action"]
    # the old version stays registered with its old goal shape
    old = gym.make("assembly2d/Assemble-v0", furniture=table, n_points=64, goal_size=64)
    assert old.observation_space["goal"].shape == (64, 64)
    assert old.reset(seed=0)[0]["goal"].shape == (64, 64)


def test_gymnasium_entry_point_registers_the_env():
    """The ``gymnasium.envs`` entry point (loaded by Gymnasium releases with plugins)."""
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="gymnasium.envs") if e.name == "assembly2d"]
    register = ep.load()
    gym.registry.pop(ENV_ID, None)
    register()
    assert ENV_ID in gym.registry and gym.spec(ENV_ID).entry_point.startswith("benchmark.envs")


def test_learned2d_draws_average_the_logits_of_several_clouds(table):
    """``draws=k``: the potential is the sigmoid of the mean logit over k clouds of the
    state; draw 0 is the one-cloud reward's own sample, so ``draws=1`` is unchanged."""
    from benchmark.rewards import Learned2D
    from builder.errors import ConfigError
    from builder.geometry import rng_for
    from builder.pointcloud import sample_state

    env = AssembleEnv(table, observe=("graph",))
    env.reset(seed=0)
    states = [s for s in env.successors(env.valid_actions()[:6])]
    class ByCloud:  # a score that moves with the draw: sigmoid of the points' mean x * 50
        def predict(self, pairs):
            pts = pairs.data.clouds(list(pairs.frame["state_id"]))[0]
            return 1 / (1 + np.exp(-50 * pts[:, :, 0].mean(axis=1).astype(np.float64)))

    one = Learned2D(table, goal=env.goal, model="silhouette")
    three = Learned2D(table, goal=env.goal, model="silhouette", draws=3)
    one.model = three.model = ByCloud()
    assert three.config()["draws"] == 3 and one.config()["draws"] == 1
    got = np.array([v for v, _ in three.scores(states)])
    # by hand: each draw's silhouette score of its own cloud, through the same predict
    logits = np.zeros(len(states))
    clouds = []
    for j in range(3):
        for s in states:
            key = ("learned2d", table.id, s.key) + ((j,) if j else ())
            one.data.put(s.id, *sample_state(table, s, 2048, rng_for(*key)))
        clouds.append(one.data.clouds([states[0].id])[0])
        p = np.clip(one.model.predict(one._pairs([s.id for s in states])), 1e-9, 1 - 1e-9)
        if j == 0:  # draws=1 is the plain score of draw 0
            np.testing.assert_array_equal([v for v, _ in one.scores(states)], p)
        logits += np.log(p) - np.log1p(-p)
    np.testing.assert_allclose(got, 1 / (1 + np.exp(-logits / 3)), rtol=1e-12)
    assert not np.array_equal(clouds[0], clouds[1]) and not np.array_equal(clouds[1], clouds[2])
    assert np.abs(got - [v for v, _ in one.scores(states)]).max() > 1e-4
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="draws"):
            Learned2D(table, goal=env.goal, model="silhouette", draws=bad)


def test_learned2d_draws_are_clouds_of_their_own_to_a_memoizing_model(table):
    """Baselines memoize a cloud's features by state id (silhouette's masks, the
    bias probe's statistics): each draw is scored under an id of its own, so draw 1 is
    not draw 0's features again."""
    from benchmark.rewards import Learned2D

    env = AssembleEnv(table, observe=("graph",))
    env.reset(seed=0)
    states = [s for s in env.successors(env.valid_actions()[:6])]

    class Memoizing:  # as silhouette: a state id's features are computed once
        def predict(self, pairs):
            memo = pairs.data.memo.setdefault("mean-x", {})
            ids = list(pairs.frame["state_id"])
            todo = [s for s in ids if s not in memo]
            if todo:
                for s, p in zip(todo, pairs.data.clouds(todo)[0], strict=True):
                    memo[s] = float(p[:, 0].mean())
            return 1 / (1 + np.exp(-50 * np.array([memo[s] for s in ids])))

    three = Learned2D(table, goal=env.goal, model="silhouette", draws=3)
    one = Learned2D(table, goal=env.goal, model="silhouette")
    three.model, one.model = Memoizing(), Memoizing()
    per_draw = three._score_draws(states)
    assert per_draw.shape == (3, len(states))
    assert not np.array_equal(per_draw[0], per_draw[1])
    assert not np.array_equal(per_draw[1], per_draw[2])
    np.testing.assert_array_equal(per_draw[0], [v for v, _ in one.scores(states)])
    three.scores(states)  # a second call scores the same clouds alike
    np.testing.assert_array_equal(three._score_draws(states), per_draw)


def test_learned2d_logit_potential_keeps_the_ranking_and_spreads_saturated_scores(table):
    """``potential="logit"``: phi is the logit of the score (of the mean logit over draws),
    so states rank as under the score, and scores that differ by 1e-4 near 1 differ by
    their logits' margin."""
    from benchmark.rewards import Learned2D
    from builder.errors import ConfigError

    env = AssembleEnv(table, observe=("graph",))
    env.reset(seed=0)
    states = [s for s in env.successors(env.valid_actions()[:6])]

    class Saturated:  # scores near 1: sigmoid(10 + 100 * the points' mean x)
        def predict(self, pairs):
            pts = pairs.data.clouds(list(pairs.frame["state_id"]))[0]
            return 1 / (1 + np.exp(-10 - 100 * pts[:, :, 0].mean(axis=1).astype(np.float64)))

    for draws in (1, 2):
        score = Learned2D(table, goal=env.goal, model="silhouette", draws=draws)
        logit = Learned2D(table, goal=env.goal, model="silhouette", draws=draws,
                          potential="logit")
        score.model = logit.model = Saturated()
        assert logit.config()["potential"] == "logit" and score.config()["potential"] == "score"
        s = np.array([v for v, _ in score.scores(states)])
        z = [(v, t) for v, t in logit.scores(states)]
        phi = np.array([v for v, _ in z])
        np.testing.assert_allclose(phi, np.log(s) - np.log1p(-s), rtol=1e-6)
        np.testing.assert_allclose([t["score"] for _, t in z], s, rtol=1e-12)
        assert (np.argsort(phi, kind="stable") == np.argsort(s, kind="stable")).all()
        assert np.ptp(s) < 1e-3 and np.ptp(phi) > 1000 * np.ptp(s) > 0
    with pytest.raises(ConfigError, match="potential"):
        Learned2D(table, goal=env.goal, model="silhouette", potential="log")


def test_learned2d_goal_view_scores_at_the_goal_drawings_azimuth(table, synthetic_data,
                                                                   tmp_path):
    """``view="goal"``: the model's only view is the goal drawing's azimuth, which the
    environment passes on, so a state's score is the searching model's per-azimuth
    score there; the search's max over azimuths is never below it."""
    from benchmark import runner
    from benchmark.rewards import Learned2D
    from builder.errors import ConfigError
    from builder.geometry import rng_for
    from builder.pointcloud import sample_state

    runner.run_one(synthetic_data, "conformity", "viewmatch", 0, get_budget("smoke"), "cpu",
                   results_dir=tmp_path)
    ckpt = str(tmp_path / "models" / "conformity__viewmatch__seed0" / "model.pt")
    kw = {"model": "viewmatch", "checkpoint": ckpt}
    env = AssembleEnv(table, reward="learned2d", observe=("graph",),
                      reward_kwargs={**kw, "view": "goal"})
    env.reset(seed=0)
    goal = env.rewarder
    assert goal.goal_azimuth == env.goal_azimuth == 45.0
    np.testing.assert_array_equal(goal.data.azimuths("test"), [45])
    assert goal.config()["view"] == "goal" and goal.config()["goal_azimuth"] == 45.0
    search = Learned2D(table, goal=env.goal, goal_azimuth=45.0, **kw)
    assert "view" not in search.config() and len(search.data.azimuths("test")) == 90
    states = env.successors(env.valid_actions()[:8])
    got = np.array([v for v, _ in goal.scores(states)])
    for s in states:
        search.data.put(s.id, *sample_state(table, s, 2048,
                                            rng_for("learned2d", table.id, s.key)))
    logits, az = search.model.azimuth_logits(search._pairs([s.id for s in states]), 1)
    np.testing.assert_allclose(got, 1 / (1 + np.exp(-logits[:, list(az).index(45)])),
                               rtol=1e-5)
    best = np.array([v for v, _ in search.scores(states)])
    assert (best >= got - 1e-6).all() and np.abs(best - got).max() > 1e-4
    for bad, match in (({"view": "front"}, "view must be"),
                       ({"view": "goal"}, "goal drawing's azimuth"),
                       ({"view": "goal", "goal_azimuth": 45.5}, "whole degree"),
                       ({"view": "goal", "goal_azimuth": 120.0}, "'test' split")):
        with pytest.raises(ConfigError, match=match):
            Learned2D(table, goal=env.goal, **{"model": "silhouette", **bad})


def test_reward_seed_runs_one_checkpoint_under_policies_of_other_seeds(synthetic_data,
                                                                       tmp_path, capsys):
    """A reward checkpoint refuses a run of another seed; ``--reward-seed`` names the seed
    it was trained with, so policies of seeds 1-2 run against the one seed-0 reward, and
    the result records both seeds."""
    import json

    from benchmark import runner
    from benchmark.cli import main

    runner.run_one(synthetic_data, "conformity", "viewmatch", 0, get_budget("smoke"), "cpu",
                   results_dir=tmp_path)
    ckpt = str(tmp_path / "models" / "conformity__viewmatch__seed0" / "model.pt")
    run = ["evaluate", "--tasks", "assembly", "--furniture", FID, "--baselines",
           "greedy-learned2d", "--budget", "smoke", "--episodes", "1", "--device", "cpu",
           "--reward-model", "viewmatch", "--reward-points", "256", "--results",
           str(tmp_path / "runs")]
    assert main([*run, "--seeds", "1", "--reward-checkpoint", ckpt]) == 2
    err = capsys.readouterr().err
    assert f"--reward-checkpoint {ckpt}: trained with seed 0; pass --reward-seed 0" in err
    assert main([*run, "--seeds", "1", "--reward-seed", "0"]) == 2  # no checkpoint
    assert "--reward-seed is the seed of a --reward-checkpoint" in capsys.readouterr().err
    assert main([*run, "--seeds", "1,2", "--reward-checkpoint", ckpt, "--reward-seed", "0"]) == 0
    for k in (1, 2):
        rec = json.loads((tmp_path / "runs" / f"assembly__greedy-learned2d__seed{k}.json")
                         .read_text())
        assert rec["seed"] == k and rec["env"]["reward_kwargs"]["seed"] == 0
        assert rec["env"]["reward_kwargs"]["checkpoint"] == ckpt


def test_learned2d_score_floor_keeps_the_margins_of_rejected_states(table):
    """``score_floor``: scores are clipped to ``[floor, 1 - floor]`` before the logit; the
    default 1e-9 makes every state the model rejects by more than ~20.7 one value, a
    smaller floor keeps their logits (and a score of exactly 1 stays finite)."""
    from benchmark.rewards import Learned2D
    from builder.errors import ConfigError

    env = AssembleEnv(table, observe=("graph",))
    env.reset(seed=0)
    states = [s for s in env.successors(env.valid_actions()[:4])]
    margins = np.array([-50.0, -80.0, 3.0, 60.0])

    class Margins:  # fixed logits per state, in the order asked
        def predict(self, pairs):
            return 1 / (1 + np.exp(-margins[: len(pairs.frame)]))

    default = Learned2D(table, goal=env.goal, model="silhouette", potential="logit")
    fine = Learned2D(table, goal=env.goal, model="silhouette", potential="logit",
                     score_floor=1e-300)
    default.model = fine.model = Margins()
    assert "score_floor" not in default.config() and fine.config()["score_floor"] == 1e-300
    got = np.array([v for v, _ in default.scores(states)])
    np.testing.assert_allclose(got, [-20.723, -20.723, 3.0, 20.723], atol=1e-3)
    got = np.array([v for v, _ in fine.scores(states)])
    np.testing.assert_allclose(got[:3], margins[:3], rtol=1e-6)
    assert 36 < got[3] < 37 and np.isfinite(got).all()  # 1 - 1e-300 is 1.0: the float below
    for bad in (0, 0.5, -1e-3, True, float("nan"), "1e-9"):
        with pytest.raises(ConfigError, match="score_floor"):
            Learned2D(table, goal=env.goal, model="silhouette", score_floor=bad)


def test_reward_providers_get_the_goal_azimuth_if_they_take_it(table, monkeypatch):
    """The environment tells providers its goal drawing's azimuth; a provider whose
    constructor does not take it (one written before) is built without it."""
    from benchmark import rewards

    class Old(rewards.RewardProvider):  # the constructor providers had before
        name = "old"

        def __init__(self, furniture, *, goal=None, bonus=1.0):
            super().__init__(furniture, goal=goal, bonus=bonus)

        def _score(self, states):
            return [(float(s.n_placed), {}) for s in states]

    class New(Old):
        def __init__(self, furniture, **kwargs):
            rewards.RewardProvider.__init__(self, furniture, **kwargs)

    monkeypatch.setitem(rewards.REWARDS, "old", Old)
    monkeypatch.setitem(rewards.REWARDS, "new", New)
    old = AssembleEnv(table, reward="old", observe=("graph",), goal_azimuth=30.0)
    new = AssembleEnv(table, reward="new", observe=("graph",), goal_azimuth=30.0)
    assert old.rewarder.goal_azimuth is None and new.rewarder.goal_azimuth == 30.0
    old.reset(seed=0)
    assert old.potential == 1.0


@pytest.mark.slow
def test_procedural_ids_take_the_build_s_version_seed(smoke2_dataset):
    """A procedural id names other furniture under another seed: the environment
    commands load a build's own with ``--data`` (its version seed), else seed 0."""
    import argparse

    from benchmark.cli import _env_furniture
    from benchmark.envs import load

    assert load("bench_proc_0000", None, 2).source.endswith("&seed=2")
    assert load("bench_proc_0000").source.endswith("&seed=0")
    ns = argparse.Namespace(furniture="bench_proc_0000", assets=None, data=str(smoke2_dataset))
    (f,) = _env_furniture(ns)
    assert f.source.endswith("&seed=2")
    (g,) = _env_furniture(argparse.Namespace(furniture="bench_proc_0000", assets=None,
                                             data=None))
    assert g.source.endswith("&seed=0")


def test_the_result_fingerprint_tells_procedural_furniture_of_two_seeds_apart():
    from benchmark.envs import load

    a = assembly_tasks.fingerprint([load("table_proc_0001", None, 0)], {})
    b = assembly_tasks.fingerprint([load("table_proc_0001", None, 2)], {})
    assert a != b
    assert a == assembly_tasks.fingerprint([load("table_proc_0001", None, 0)], {})
