"""The assembly environment on the real IKEA models (skipped without the assets)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import benchmark  # noqa: F401 - registers the environment
from benchmark.envs import ENV_ID, AssembleEnv, InvalidActionError, RecordEpisodes, load
from builder.bench import V1_FURNITURE

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets" / "ikea-furniture"
ASSETS = Path(os.environ.get("ASSEMBLY2D_ASSETS") or SHARED)
pytestmark = pytest.mark.skipif(
    not (ASSETS / "chair_ivar_0668.xml").is_file(),
    reason=f"IKEA assets not found at {ASSETS} (set ASSEMBLY2D_ASSETS)",
)
#: Small observations keep the checks fast; the semantics do not depend on them.
SMALL = {"n_points": 64, "goal_size": 64}
FAST = ["chair_ivar_0668", "chair_bernhard_0146", "table_lack_0825"]


@pytest.fixture(scope="module")
def furniture():
    cache: dict = {}

    def get(fid):
        if fid not in cache:
            cache[fid] = load(fid, ASSETS)
        return cache[fid]

    return get


def _check(fid, furniture):
    env = gym.make(ENV_ID, furniture=furniture(fid), render_mode="rgb_array", **SMALL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]  # not even a warning


@pytest.mark.parametrize("fid", FAST)
def test_check_env(fid, furniture):
    _check(fid, furniture)


@pytest.mark.slow
@pytest.mark.parametrize("fid", V1_FURNITURE)
def test_check_env_every_v1_furniture(fid, furniture):
    _check(fid, furniture)


def test_make_by_id_with_assets_and_truncation():
    env = gym.make(ENV_ID, furniture="chair_ivar_0668", assets=str(ASSETS), reward="oracle3d",
                   max_steps=3, **SMALL)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"nodes", "adjacency", "node_mask", "points", "goal"}
    assert obs["points"].shape == (64, 6) and obs["goal"].shape == (64, 64, 1)
    masked = int(np.flatnonzero(info["action_mask"] == 0)[0])
    for k in range(3):
        obs, r, term, trunc, info = env.step(masked)
        assert not term and trunc == (k == 2) and info["invalid_action"]


def _rollout(env, seed, policy_seed):
    """Observations, rewards and infos of one episode of masked random actions."""
    rng = np.random.default_rng(policy_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    while True:
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            return out


def _same(a, b):
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        assert ra == rb
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ia["state_id"] == ib["state_id"]
        np.testing.assert_array_equal(ia["action_mask"], ib["action_mask"])


def test_same_seed_same_episode(furniture):
    f = furniture("chair_ivar_0668")
    one, two = AssembleEnv(f, **SMALL), AssembleEnv(f, **SMALL)
    first = _rollout(one, 7, 1)
    _same(first, _rollout(two, 7, 1))  # a fresh environment
    _rollout(one, 3, 2)  # another episode in between
    _same(first, _rollout(one, 7, 1))  # the same environment again
    other = _rollout(AssembleEnv(f, **SMALL), 8, 1)
    assert not np.array_equal(other[0][0]["points"], first[0][0]["points"])  # seed matters


def _brute_force_mask(env) -> np.ndarray:
    """The dataset enumeration's validity rules, evaluated from scratch."""
    sp, node = env.space, env._node
    placed = node.placed()
    occupied = {node.assign[c] for c in placed}
    mask = np.zeros(env.action_space.n, bool)
    for spec, opt in zip(env.actions, env._opt_of, strict=True):
        if node.assign[spec.to] is None or node.assign[spec.part] is not None:
            continue
        _, pid, _, _ = sp.place(spec.to, *node.assign[spec.to], spec.part, opt)
        gb = int(sp.group_of[spec.part])
        if (gb, pid) in occupied:
            continue
        if any(sp.collides(c, *node.assign[c], spec.part, gb, pid) for c in placed):
            continue
        mask[spec.index] = True
    return mask


@pytest.mark.parametrize("fid", ["chair_ivar_0668", "bookcase_besta_0165"])
def test_incremental_mask_matches_the_enumeration_rules(fid, furniture):
    env = AssembleEnv(furniture(fid), **SMALL)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        obs, info = env.reset(seed=seed)
        while True:
            np.testing.assert_array_equal(info["action_mask"], _brute_force_mask(env))
            np.testing.assert_array_equal(env.action_masks(), info["action_mask"])
            a = int(rng.choice(env.valid_actions()))
            obs, r, term, trunc, info = env.step(a)
            if term or trunc:
                break
        assert term and (info["n_placed"] == env.furniture.n_parts or info["dead_end"])


def test_invalid_actions_change_nothing(furniture):
    env = AssembleEnv(furniture("chair_ivar_0668"), invalid_penalty=0.25, **SMALL)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(0)
    obs, info = env.reset(seed=0)
    n = env.action_space.n
    masked = int(np.flatnonzero(info["action_mask"] == 0)[0])
    for bad in (masked, n, -1, np.int64(n + 5)):
        o2, r, term, trunc, i2 = env.step(bad)
        assert r == -0.25 and not term and i2["invalid_action"]
        assert i2["state_id"] == info["state_id"]
        np.testing.assert_array_equal(i2["action_mask"], info["action_mask"])
        for k in obs:
            np.testing.assert_array_equal(o2[k], obs[k])
    for bad in (1.5, "3", np.array([1, 2]), True, None):
        with pytest.raises(InvalidActionError):
            env.step(bad)
    assert env._t == 4  # the refused ones did not even count
    # a valid action after all that still works, given as a 0-d array
    good = np.array(env.valid_actions()[0])
    _, _, _, _, i3 = env.step(good)
    assert not i3["invalid_action"] and i3["n_placed"] == 2


def test_terminal_state_refuses_further_actions(furniture):
    env = AssembleEnv(furniture("chair_bernhard_0146"), **SMALL)
    obs, info = env.reset(seed=0)
    while True:
        va = env.valid_actions()
        obs, r, term, trunc, info = env.step(int(va[np.argmax(env.peek(va))]))
        if term:
            break
    assert info["success"] and not info["action_mask"].any()
    _, r, term, trunc, i2 = env.step(0)
    assert term and i2["invalid_action"] and r == -env.invalid_penalty and i2["success"]


def _greedy(env, seed=0):
    obs, info = env.reset(seed=seed)
    margins = []
    while True:
        va = env.valid_actions()
        r = env.peek(va)
        correct = np.array([env._valid[i][3] for i in va])
        if correct.any() and (~correct).any():
            margins.append(r[correct].min() - r[~correct].max())
        obs, rew, term, trunc, info = env.step(int(va[np.argmax(r)]))
        assert rew == pytest.approx(r.max())  # peek predicted the reward
        if term or trunc:
            return info, margins


@pytest.mark.parametrize("fid", FAST + ["bookcase_besta_0165"])
def test_greedy_oracle_assembles_and_ranks_correct_first(fid, furniture):
    env = AssembleEnv(furniture(fid), observe=("graph",))
    info, margins = _greedy(env)
    assert info["success"] and info["correct_connections"] == env.furniture.n_parts - 1
    assert margins and min(margins) > 0  # every correct attach beats every wrong one
    assert info["potential"] == pytest.approx(1.0)


@pytest.mark.slow
@pytest.mark.parametrize("fid", V1_FURNITURE)
def test_greedy_oracle_every_v1_furniture(fid, furniture):
    env = AssembleEnv(furniture(fid), observe=("graph",))
    info, margins = _greedy(env)
    assert info["success"] and min(margins) > 0


def test_oracle_measures(furniture):
    from benchmark.rewards import Oracle3D

    f = furniture("chair_ivar_0668")
    env = AssembleEnv(f, observe=("graph",))
    env.reset(seed=0)
    oracle = env.rewarder
    seed_only = oracle.measures(env.state)
    assert seed_only["incorrectness"] == 0 and seed_only["icp_shift"] < 1e-9
    share = f.parts[f.seed].area / sum(p.area for p in f.parts)
    assert 1 - seed_only["incompleteness"] == pytest.approx(share, abs=0.02)
    # a wrong attach costs; the same geometry scores the same (cached or not)
    wrong = next(i for i in env.valid_actions() if not env._valid[i][3])
    env.step(int(wrong))
    m = oracle.measures(env.state)
    assert m["phi"] < seed_only["phi"] and m["incorrectness"] > 0
    assert oracle.potential(env.state) == pytest.approx(m["phi"])
    plain = Oracle3D(f, part_aware=False)
    assert plain.measures(env.state)["phi"] >= m["phi"] - 1e-12  # labels only make it stricter


def test_learned2d_silhouette(furniture):
    from benchmark.rewards import make_reward
    from builder.errors import ConfigError

    f = furniture("chair_ivar_0668")
    env = AssembleEnv(f, reward="learned2d", observe=("graph",))
    env.reset(seed=0)
    start = env.potential
    info, _ = _greedy(env)
    assert 0.0 <= start <= 1.0 and 0.0 <= env.potential <= 1.0
    assert env.potential > start  # the whole chair matches its drawing better than the seed
    with pytest.raises(ConfigError, match="trains; pass a checkpoint"):
        make_reward("learned2d", f, goal=env.goal, model="bias-probe")
    with pytest.raises(ConfigError, match="not a conformity baseline"):
        make_reward("learned2d", f, goal=env.goal, model="random-policy")


def test_states_are_dataset_states(furniture):
    """The environment's complete state has the enumeration's state id."""
    from builder.states import EnumerationConfig, enumerate_states

    f = furniture("chair_bernhard_0146")
    env = AssembleEnv(f, observe=("graph",))
    info, _ = _greedy(env)
    enum = enumerate_states(f, EnumerationConfig())
    assert info["state_id"] == enum.complete.id
    ids = {s.id for s in enum.states}
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(20):  # random two-part states: each one the enumeration knows
        obs, info = env.reset(seed=int(rng.integers(1000)))
        obs, r, term, trunc, info = env.step(int(rng.choice(env.valid_actions())))
        seen += info["state_id"] in ids
    assert seen == 20


def test_record_episodes_mcap(furniture, tmp_path):
    from mcap.reader import make_reader

    from builder.sequence import decode_pointcloud

    env = RecordEpisodes(AssembleEnv(furniture("chair_ivar_0668"), observe=("graph",)),
                         tmp_path, episodes=[1], metadata={"note": "test"})
    lengths = []
    for seed in range(2):
        steps = len(_rollout(env, seed, seed)) - 1
        lengths.append(steps)
    assert [p.name for p in env.written] == ["chair_ivar_0668__ep001.mcap"]
    with open(env.written[0], "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts[c.id]
                  for c in summary.channels.values()}
        assert counts == {"/episode/drawing": 1, "/episode/pointcloud": lengths[1] + 1,
                          "/episode/step": lengths[1] + 1}
        schemas = {summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert schemas == {"foxglove.CompressedImage", "foxglove.PointCloud",
                           "assembly2d.AssembleStep"}
        steps = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/episode/step"])]
        clouds = [json.loads(m.data) for _, _, m in
                  reader.iter_messages(topics=["/episode/pointcloud"])]
        meta = next(iter(reader.iter_metadata())).metadata
    assert steps[0]["action"] is None and steps[-1]["terminated"]
    assert all(s["attach"]["part_name"] for s in steps[1:])
    assert decode_pointcloud(clouds[-1]).shape == (2048, 6)
    assert meta["furniture"] == "chair_ivar_0668" and meta["note"] == "test"
