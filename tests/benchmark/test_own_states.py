"""conformity-ivar: one furniture's own states divided by state, the states an agent meets,
and the learned2d reward trained on them when no checkpoint is given."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmark.registry import get_task
from benchmark.tasks import OWN_DIVISION, OwnStates, own_state_division
from builder.camera import view_azimuths
from tests.builder.assets_path import ikea_assets


def _own(data) -> tuple[OwnStates, str]:
    st = data.states
    fid = sorted(st["furniture_id"].unique())[0]
    return OwnStates("own-test", fid), fid


def test_division_is_seeded_disjoint_and_stratified(synthetic_data):
    _, fid = _own(synthetic_data)
    st = synthetic_data.states
    div = own_state_division(st, fid)
    mine = st[st["furniture_id"] == fid]
    # every state but the complete one, exactly once
    assert set(div.index) == set(mine.loc[mine["kind"] != "complete", "state_id"])
    assert set(div) <= {name for name, _ in OWN_DIVISION}
    assert div.equals(own_state_division(st.sample(frac=1.0, random_state=3), fid))
    # per stratum the shares follow the bounds: within one state of 70/10/20
    kinds = mine.set_index("state_id").loc[div.index]
    for _, g in kinds.groupby(["kind", "n_placed"]):
        n = len(g)
        got = div.loc[g.index].value_counts()
        for (name, upper), lower in zip(OWN_DIVISION, (0.0, 0.7, 0.8), strict=True):
            assert abs(got.get(name, 0) - (upper - lower) * n) <= 1


def test_pairs_label_correct_states_and_hold_states_out(synthetic_data):
    task, fid = _own(synthetic_data)
    st = synthetic_data.states.set_index("state_id")
    div = own_state_division(synthetic_data.states, fid)
    complete = st.index[(st["furniture_id"] == fid) & (st["kind"] == "complete")][0]
    az = synthetic_data.views.set_index("view_id")["azimuth"]
    seen: dict[str, set] = {}
    for split in ("train", "validation", "test"):
        f = task.build(synthetic_data, split)
        kinds = st.loc[f["state_id"], "kind"].to_numpy()
        pos = f["label"].to_numpy() == 1
        assert pos.sum() == (~pos).sum() > 0
        # positives: correct so far (complete or incomplete); negatives: misassembled
        assert set(kinds[pos]) <= {"complete", "incomplete"}
        assert set(kinds[~pos]) == {"misassembled"}
        own = set(f["state_id"]) - {complete}
        # positives cycle through the complete state and the split's correct states
        correct = {complete, *div.index[(div == split).to_numpy()
                                        & (st.loc[div.index, "kind"] == "incomplete").to_numpy()]}
        assert set(f.loc[pos, "state_id"]) <= correct
        if pos.sum() >= len(correct):
            assert set(f.loc[pos, "state_id"]) == correct
        assert (div.loc[sorted(own)] == split).all()
        seen[split] = own
        assert (f["furniture_id"] == fid).all() and f["pair_id"].is_unique
        if split == "test":  # the test protocol's front views only
            assert set(az.loc[f["view_id"]]) <= set(view_azimuths("test"))
        assert f.equals(task.build(synthetic_data, split))  # deterministic
    assert not (seen["train"] & seen["test"]) and not (seen["train"] & seen["validation"])


def test_conformity_ivar_is_registered():
    task = get_task("conformity-ivar")
    assert isinstance(task, OwnStates) and task.furniture_id == "chair_ivar_0668"
    assert get_task("assembly-thesis").reward_task == "conformity-ivar"
    assert get_task("assembly").reward_task == "conformity-progress"  # unseen furniture


def _ivar():
    from benchmark.envs import load

    return load("chair_ivar_0668", ikea_assets())


def test_successors_are_the_states_steps_reach():
    from benchmark.envs import AssembleEnv

    env = AssembleEnv(_ivar(), observe=("graph",))
    env.reset(seed=0)
    valid = env.valid_actions()
    invalid = int(np.setdiff1d(np.arange(env.action_space.n), valid)[0])
    got = env.successors([*valid[:5].tolist(), invalid])
    assert got[-1] is None
    for a, s in zip(valid[:5].tolist(), got[:5], strict=True):
        env.reset(seed=0)
        env.step(a)
        assert env.state.id == s.id


def test_reachable_states_hold_every_successor_of_correct_states():
    from benchmark.envs import AssembleEnv
    from benchmark.own_states import reachable_states

    f = _ivar()
    found = {s.id: s for s in reachable_states(f, episodes=3)}
    assert sum(s.kind == "complete" for s in found.values()) == 1
    # the seed state and each correct state one attach on: all their successors are there
    env = AssembleEnv(f, observe=("graph",))
    env.reset(seed=0)
    first = env.valid_actions()
    correct = [a for a, s in zip(first.tolist(), env.successors(first), strict=True)
               if s.kind == "incomplete"]
    assert correct
    for path in [[], *([a] for a in correct)]:
        env.reset(seed=0)
        for a in path:
            env.step(a)
        valid = env.valid_actions()
        assert all(s.id in found for s in env.successors(valid))
    # the random episodes reach states with more misplaced parts than the dataset's two
    assert max(len(s.wrong) for s in found.values()) > 2


@pytest.mark.slow
def test_assembly_thesis_trains_its_reward_model(smoke_dataset, tmp_path, capsys):
    """No --reward-checkpoint: the model is trained on conformity-ivar, saved, and used."""
    from benchmark.cli import main

    out = tmp_path / "results"
    rc = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "greedy-learned2d",
               "--reward-model", "viewmatch", "--budget", "smoke", "--episodes", "1",
               "--data", str(smoke_dataset), "--assets", str(ikea_assets()),
               "--results", str(out), "--device", "cpu", "--reward-points", "512"])
    assert rc == 0
    rec = json.loads((out / "assembly-thesis__greedy-learned2d__seed0.json").read_text())
    assert rec["env"]["reward_kwargs"]["n_points"] == 512  # the reward's cloud, not the data's
    trained = rec["baseline_config"]["reward_training"]
    assert trained["task"] == "conformity-ivar" and trained["model"] == "viewmatch"
    assert (out / "models" / "conformity-ivar__viewmatch__seed0" / "model.pt").is_file()
    assert rec["env"]["reward_kwargs"]["checkpoint"] == trained["checkpoint"]
    conf = json.loads((out / "conformity-ivar__viewmatch__seed0.json").read_text())
    assert conf["dataset"]["states_extended"]["added"] > 0
    assert conf["metrics"]["auroc"]["value"] == trained["auroc"]["value"]


@pytest.mark.slow
def test_resampled_clouds_are_fresh_keyed_draws_of_the_posed_states(smoke_dataset):
    """Draw k of a state the environment poses is its own sample (seeded by state and k),
    the stored clouds stay as they were, and a state it cannot pose keeps its cloud."""
    from benchmark.data import ASSETS_MEMO, BenchmarkData
    from benchmark.own_states import OwnStatesData
    from builder.geometry import rng_for
    from builder.pointcloud import sample_state

    data = BenchmarkData(smoke_dataset)
    data.memo[ASSETS_MEMO] = ikea_assets()
    own = OwnStatesData(smoke_dataset, "chair_ivar_0668", assets=ikea_assets(), episodes=3)
    assert own.describe()["states_extended"]["resampled"] == own.n_posed > own.n_extra
    st = own.states[own.states["furniture_id"] == "chair_ivar_0668"]
    ids = list(st["state_id"][:40])
    posed = [i for i in ids if i in own._posed]
    stored_before = own.clouds(ids, normals=True)[0].copy()
    p1, n1 = own.resampled_clouds(ids, 1)
    p1b, _ = own.resampled_clouds(ids, 1)
    p2, _ = own.resampled_clouds(ids, 2)
    assert p1.shape == stored_before.shape and p1.dtype == n1.dtype == np.float32
    np.testing.assert_array_equal(p1, p1b)
    np.testing.assert_array_equal(own.clouds(ids, normals=True)[0], stored_before)  # untouched
    for k, sid in enumerate(ids):
        if sid in own._posed:
            want = sample_state(own._f, own._posed[sid], p1.shape[1],
                                rng=rng_for(own._seed, sid, "points", "draw", 1))[0]
            np.testing.assert_array_equal(p1[k], want)
            assert not np.array_equal(p1[k], p2[k]) and not np.array_equal(p1[k], stored_before[k])
        else:
            np.testing.assert_array_equal(p1[k], stored_before[k])
    assert posed
    with pytest.raises(ValueError, match="draw"):
        own.resampled_clouds(ids, 0)


def test_decision_states_hold_every_successor_along_correct_paths():
    """From the seed state to the complete one, a path of correct states whose every
    successor is collected; the same furniture gives the same states."""
    from benchmark.envs import AssembleEnv
    from benchmark.own_states import decision_states

    f = _ivar()
    got = decision_states(f, paths=1)
    ids = [s.id for s in got]
    assert ids == [s.id for s in decision_states(f, paths=1)]  # seeded
    assert len(set(ids)) == len(ids)
    assert sum(s.kind == "complete" for s in got) == 1
    env = AssembleEnv(f, observe=("graph",))
    env.reset(seed=0)
    assert ids[0] == env.state.id  # the seed state first
    found = set(ids)
    path: list[int] = []
    while env.state.kind != "complete":
        valid = env.valid_actions()
        assert all(s.id in found for s in env.successors(valid))
        # the path goes on through a correct successor whose successors are all collected
        # (or the complete state); find it by trying each
        for a, s in zip(valid.tolist(), env.successors(valid), strict=True):
            if s.kind == "misassembled":
                continue
            env.reset(seed=0)
            for b in [*path, a]:
                env.step(b)
            nxt = env.valid_actions()
            if env.state.kind == "complete" or all(
                    t.id in found for t in env.successors(nxt)):
                path.append(a)
                break
        else:
            raise AssertionError(f"no collected path on from {env.state.id}")
    assert len(path) == f.n_parts - 1
    assert len(decision_states(f, paths=2)) > len(got)


@pytest.mark.slow
def test_conformity_decisions_adds_the_attaches_to_progress_pairs(smoke2_dataset):
    """The task is conformity-progress's pairs plus, per furniture, decision states labelled
    correct so far, capped, seeded; built from generated furniture with no assets."""
    from benchmark.data import BenchmarkData
    from benchmark.own_states import DecisionStatesData
    from benchmark.tasks import DECISION_NEGATIVES

    task = get_task("conformity-decisions")
    assert task.needs_assets and get_task("conformity-progress").name == "conformity-progress"
    data = BenchmarkData(smoke2_dataset)
    ext = task.extend(data)
    assert isinstance(ext, DecisionStatesData) and task.extend(data) is ext  # memoized
    # the walks are seeded per furniture: the same states in one process as in a pool
    assert DecisionStatesData(smoke2_dataset, workers=1).decisions == ext.decisions
    assert set(ext.decisions) == set(data.states["furniture_id"])
    assert ext.describe()["states_extended"]["added"] == ext.n_extra > 0
    st = ext.states.set_index("state_id")
    assert st.index.is_unique
    for split in ("train", "validation", "test"):
        pairs = task.pairs(data, split)
        f = pairs.frame
        dec = f["pair_id"].str.contains("/dec/").to_numpy()
        base = get_task("conformity-progress").pairs(BenchmarkData(smoke2_dataset), split)
        # the dataset's pairs, unchanged
        assert f[~dec].reset_index(drop=True).equals(base.frame.reset_index(drop=True))
        assert dec.any() and f["pair_id"].is_unique
        d = f[dec]
        kinds = st.loc[d["state_id"], "kind"].to_numpy()
        pos = d["label"].to_numpy() == 1
        assert pos.sum() == (~pos).sum()
        assert set(kinds[pos]) <= {"complete", "incomplete"}
        assert set(kinds[~pos]) == {"misassembled"}
        assert (st.loc[d["state_id"], "split"] == split).all()
        assert (d.groupby("furniture_id")["label"].apply(lambda x: (x == 0).sum())
                <= DECISION_NEGATIVES).all()
        for fid, g in d.groupby("furniture_id"):
            assert set(g["state_id"]) <= set(ext.decisions[fid])
        # every pair's cloud can be read: the stored one, or the builder's draw of an extra
        ids, p, n, inv = pairs.clouds(normals=True)
        assert p.shape == n.shape == (len(ids), p.shape[1], 3) and np.isfinite(p).all()
        assert len(inv) == len(f)
        # cache=False keeps no extra cloud, and draws the same one as a cached read
        extra = [i for i in ids if i in ext._extra][:20]
        ext._extra_clouds.clear()
        uncached = ext.clouds(extra, normals=True, cache=False)
        assert not ext._extra_clouds
        np.testing.assert_array_equal(uncached[0], ext.clouds(extra, normals=True)[0])
        assert len(ext._extra_clouds) == len(extra)
        again = task.build(ext, split).sort_values("pair_id").reset_index(drop=True)
        assert again.equals(f[list(again.columns)].reset_index(drop=True))  # deterministic


@pytest.mark.slow
def test_reward_task_trains_the_reward_model_on_conformity_decisions(smoke_dataset, tmp_path):
    """--reward-task replaces the assembly task's own reward data; the result says so."""
    from benchmark.cli import main

    out = tmp_path / "results"
    rc = main(["evaluate", "--tasks", "assembly-thesis", "--baselines", "greedy-learned2d",
               "--reward-model", "viewmatch", "--reward-task", "conformity-decisions",
               "--budget", "smoke", "--episodes", "1", "--data", str(smoke_dataset),
               "--assets", str(ikea_assets()), "--results", str(out), "--device", "cpu",
               "--reward-points", "512"])
    assert rc == 0
    rec = json.loads((out / "assembly-thesis__greedy-learned2d__seed0.json").read_text())
    trained = rec["baseline_config"]["reward_training"]
    assert trained["task"] == "conformity-decisions"
    assert (out / "models" / "conformity-decisions__viewmatch__seed0" / "model.pt").is_file()
    conf = json.loads((out / "conformity-decisions__viewmatch__seed0.json").read_text())
    assert conf["dataset"]["states_extended"]["source"].endswith("decision_states")


@pytest.mark.parametrize("extra, message", [
    (["--reward-checkpoint", "x.pt"], "--reward-task names what"),
    (["--reward-task", "assembly"], "is not a conformity task"),
    (["--reward-task", "conformity-decisons"], "conformity-decisions"),  # did you mean
])
def test_reward_task_refuses_what_it_cannot_train(extra, message, tmp_path, capsys):
    from benchmark.cli import main

    argv = ["evaluate", "--tasks", "assembly-thesis", "--baselines", "greedy-learned2d",
            "--reward-model", "viewmatch", "--budget", "smoke", "--results",
            str(tmp_path / "r"), "--assets", str(ikea_assets())]
    if "--reward-task" not in extra:
        extra = ["--reward-task", "conformity-decisions", *extra]
    assert main([*argv, *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the run's info line
    assert err.startswith("error:") and message in err
    assert not (tmp_path / "r").exists()


def test_decision_walk_records_every_step_s_successors_and_which_are_right():
    """decision_walk's decisions: one per attach of the path, each the successors of the
    state decided in with their labels; the next decision is in a right successor."""
    from benchmark.envs import AssembleEnv
    from benchmark.own_states import decision_states, decision_walk

    f = _ivar()
    states, decisions = decision_walk(f, paths=1)
    assert [s.id for s in states] == [s.id for s in decision_states(f, paths=1)]
    kind = {s.id: s.kind for s in states}
    assert len(decisions) == f.n_parts - 1 and decisions[0]["state"] == states[0].id
    for d in decisions:
        assert len(d["successors"]) == len(d["right"]) > 0
        assert d["right"] == [kind[s] != "misassembled" for s in d["successors"]]
        assert any(d["right"]) and not all(d["right"])
    for d, nxt in zip(decisions[:-1], decisions[1:], strict=True):
        assert nxt["state"] in {s for s, r in zip(d["successors"], d["right"], strict=True) if r}
    assert any(kind[s] == "complete" for s in decisions[-1]["successors"])
    # the successors are the environment's, in its action order
    env = AssembleEnv(f, observe=("graph",))
    env.reset(seed=0)
    assert [s.id for s in env.successors(env.valid_actions())] == decisions[0]["successors"]


@pytest.mark.slow
def test_conformity_ranking_groups_each_decision_s_successors(smoke2_dataset):
    """Per decision: up to 3 right and 20 wrong distinct successors, one drawing of the
    furniture, ids naming the decision; seeded."""
    from benchmark.data import BenchmarkData
    from benchmark.tasks import RANKING_RIGHT, RANKING_WRONG, decision_of

    task = get_task("conformity-ranking")
    assert task.needs_assets
    data = BenchmarkData(smoke2_dataset)
    assert data.version_seed == 2
    ext = task.extend(data)
    st = ext.states.set_index("state_id")
    # the walks are on the build's furniture (its version seed): each starts in one of
    # the build's states (under seed 0 a procedural id is another furniture, none of
    # whose states the build holds)
    built = set(data.states["state_id"])
    assert all(g[0]["state"] in built for g in ext.decision_groups.values())
    for split in ("train", "test"):
        f = task.pairs(data, split).frame
        assert f["pair_id"].is_unique and (f["split"] == split).all()
        dec = decision_of(f["pair_id"])
        assert len(set(dec)) > 1
        for g, rows in f.groupby(dec):
            y = rows["label"].to_numpy()
            assert 1 <= (y == 1).sum() <= RANKING_RIGHT and 1 <= (y == 0).sum() <= RANKING_WRONG
            assert rows["view_id"].nunique() == 1 and rows["state_id"].is_unique
            fid = rows["furniture_id"].iloc[0]
            assert (rows["state_furniture_id"] == fid).all() and g.startswith(f"{fid}/rank/")
            kinds = st.loc[rows["state_id"], "kind"].to_numpy()
            assert set(kinds[y == 1]) <= {"complete", "incomplete"}
            assert set(kinds[y == 0]) == {"misassembled"}
            # each successor of the decision's state: the walk's own
            k = int(g.rsplit("/", 1)[1])
            walked = ext.decision_groups[fid][k]
            assert set(rows["state_id"]) <= set(walked["successors"])
        views = data.views.set_index("view_id")
        assert (views.loc[f["view_id"], "furniture_id"].to_numpy()
                == f["furniture_id"].to_numpy()).all()
        assert (views.loc[f["view_id"], "split"] == split).all()
        again = task.build(ext, split).sort_values("pair_id").reset_index(drop=True)
        assert again.equals(f[list(again.columns)].reset_index(drop=True))  # deterministic
