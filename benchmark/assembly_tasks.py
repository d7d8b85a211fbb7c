"""The assembly tasks: policies assemble furniture in :class:`benchmark.envs.AssembleEnv`.

``assembly``
    The version-1 test furniture (docs/design.md, "Versions"): bookcase_hensvik_0565,
    chair_balser_0115, table_benno_0141, table_dalom_0267.
``assembly-thesis``
    chair_ivar_0668 alone, the thesis' RL experiment. A ``learned2d`` reward model that
    trains and gets no checkpoint is trained on Ivar's own states, as in the thesis:
    the ``train`` split of the conformity task ``conformity-ivar`` (Ivar's states other
    than the complete one divided 70/10/20 into train/validation/test,
    :func:`benchmark.tasks.own_state_division`), see :func:`train_reward`.

Only the IKEA assets are needed (``--assets`` or ``$ASSEMBLY2D_ASSETS``), not a built
dataset. Protocol, per (task, policy, seed): for each furniture a fresh policy (trained
on that furniture when it trains, as in AssembleRL: the action list is the
furniture's own), then :data:`EPISODES` episodes; episode ``k`` resets the
environment with ``stable_seed("assembly", task, seed, furniture, k)``. The
environment is built with the policy's reward (:attr:`benchmark.interfaces.Policy.reward`);
the metrics do not depend on it:

- ``success_rate``: episodes ending complete and correct (every part placed, each
  where a part of its group belongs);
- ``correct_connection_rate``: correctly placed parts / (parts - 1), per episode
  (AssembleRL's SRcon);
- ``episode_length``: steps (invalid ones included); ``dead_end_rate``: episodes
  ending with parts left but no valid action; ``invalid_rate``: share of steps
  that were invalid actions; ``return``: under the policy's own reward (compare
  only between policies of one reward). Each episode also records ``potential_sum``,
  the sum of ``phi`` of the states after each valid step: the return of a reward that
  is the score itself at every step, as the thesis' (docs/benchmark.md, Assembly).

Each metric is the mean over episodes with a 95% two-stage bootstrap interval
(furniture with replacement, then episodes), as the conformity metrics; per furniture
and per class too. Results use the conformity results' envelope
(:mod:`benchmark.results`) with ``task_kind = "assembly"``.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from benchmark import results
from benchmark.budget import Budget
from benchmark.interfaces import AssemblyTask, Policy, option_kwargs
from benchmark.metrics import ASSEMBLY_METRICS, cluster_bootstrap_weights
from benchmark.registry import get_baseline, get_task, register_task
from builder import assets as assets_mod
from builder.errors import ConfigError
from builder.geometry import rng_for, stable_seed
from builder.versions import V1_SPLITS

#: The version-1 test split, from the version config (docs/design.md, "Versions").
V1_TEST = tuple(sorted(i for c in V1_SPLITS.values() for i in c["test"]))
THESIS = ("chair_ivar_0668",)
#: Episodes per furniture and seed.
EPISODES = {"smoke": 3, "cpu": 20, "full": 100}
METRICS = ASSEMBLY_METRICS
#: Episode field behind each metric.
_FIELD = {"success_rate": "success", "correct_connection_rate": "correct_rate",
          "episode_length": "length", "return": "return", "dead_end_rate": "dead_end",
          "invalid_rate": "invalid_share"}
DATASET_NAME = "assembly2d-env"


ASSEMBLY = register_task(AssemblyTask(
    "assembly",
    "attach parts from the seed part to the complete furniture (Gymnasium env, action mask); "
    "success, correct connections, episode length on the version-1 test furniture",
    V1_TEST, "test", reward_task="conformity-progress"))
ASSEMBLY_THESIS = register_task(AssemblyTask(
    "assembly-thesis",
    "the assembly task on chair_ivar_0668 alone, the thesis' RL experiment",
    THESIS, "validation", reward_task="conformity-ivar"))


# ----------------------------------------------------------------------- metrics
def _summary(values: dict[str, np.ndarray], groups: np.ndarray, n_resamples: int,
             rng: np.random.Generator) -> dict:

    n = len(groups)
    w = cluster_bootstrap_weights(groups, n_resamples, rng) if n_resamples > 0 and n else None
    out: dict = {}
    for m in METRICS:
        v = values[m]
        value = float(v.mean()) if n else None
        ci = None
        if w is not None:
            reps = (w @ v) / np.maximum(w.sum(axis=1), 1e-12)
            ci = [float(np.percentile(reps, 2.5)), float(np.percentile(reps, 97.5))]
        out[m] = {"value": value, "ci95": ci}
    out["n_episodes"] = int(n)
    out["n_furniture"] = int(len(np.unique(groups))) if n else 0
    return out


def report(episodes: list[dict], *, task: str, n_resamples: int) -> dict:
    """``metrics``, ``per_class`` and ``per_furniture`` of a run's episodes.

    Parameters
    ----------
    episodes : list of dict
        Each with ``furniture``, ``class`` and the fields of :data:`_FIELD`.
    task : str
        Seeds the bootstrap (every policy of a task is resampled alike).
    """
    groups = np.array([e["furniture"] for e in episodes], dtype=object)
    classes = np.array([e["class"] for e in episodes], dtype=object)
    values = {m: np.array([float(e[_FIELD[m]]) for e in episodes]) for m in METRICS}

    def sub(mask, *keys):
        return _summary({m: v[mask] for m, v in values.items()}, groups[mask], n_resamples,
                        rng_for("bootstrap", task, *keys))

    everything = np.ones(len(episodes), bool)
    return {
        "metrics": sub(everything, "all"),
        "per_class": {c: sub(classes == c, "class", c) for c in sorted(set(classes))},
        "per_furniture": {f: sub(groups == f, "furniture", f) for f in sorted(set(groups))},
    }


# ------------------------------------------------------------------------ running
def fingerprint(furniture: list, env_kwargs: dict) -> str:
    """sha256 of the furniture (ids and source file hashes; a generated furniture, which has
    no files, by its source, which names its version seed) and the environment settings."""
    # lazy: the environment (renderer, physics) only when an assembly task runs
    from benchmark.envs import ENV_ID

    spec = {
        "env": ENV_ID,
        # source files (IKEA) are the furniture; a procedural id is ambiguous across
        # version seeds, its source string is not (IKEA fingerprints are unchanged)
        "furniture": {f.id: dict(sorted(f.source_files.items())) or {"source": f.source}
                      for f in furniture},
        "env_kwargs": {k: env_kwargs[k] for k in sorted(env_kwargs)},
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()


def _episode(env, policy, seed: int) -> dict:
    policy.reset(seed)
    obs, info = env.reset(seed=seed)
    total, steps, invalid, scores = 0.0, 0, 0, 0.0
    times = []
    while True:
        action = policy.act(env.unwrapped, obs, info)
        t0 = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(action)
        times.append(time.perf_counter() - t0)
        total += float(reward)
        steps += 1
        invalid += int(info["invalid_action"])
        scores += 0.0 if info["invalid_action"] else float(info["potential"])
        if terminated or truncated:
            break
    return {
        "success": bool(info["success"]),
        "correct_connections": info["correct_connections"],
        "wrong_connections": info["wrong_connections"],
        "correct_rate": info["correct_connections"] / max(1, info["n_connections"]),
        "length": steps,
        "return": total,
        "potential_sum": scores,
        "dead_end": bool(info["dead_end"]),
        "invalid_share": invalid / steps,
        "final_state": info["state_id"],
        "final_kind": info["kind"],
        "step_s": times,
    }


def train_reward(task_name: str, model: str, seed: int, budget: Budget, device: str, *,
                 data, results_dir: str | Path, options: dict | None = None,
                 reward_task: str | None = None) -> dict:
    """Train the ``learned2d`` reward model of an assembly task as the task says.

    Runs the conformity baseline ``model`` on the task's :attr:`AssemblyTask.reward_task`
    (or on ``reward_task``, a conformity task, when given: e.g. ``conformity-decisions``)
    (:func:`benchmark.runner.run_one`: fit on its ``train`` split, scored on its ``test``
    split, result and checkpoint written under ``results_dir``).

    Returns
    -------
    dict
        ``checkpoint`` (the ``model.pt`` written), ``task``, ``model``, ``seed``,
        ``result`` (the conformity result file), ``dataset``, ``auroc`` and ``hard_auroc``
        on the held-out ``test`` split, ``fit_s``.
    """
    # lazy: the runner imports the metrics machinery; only reward training needs it
    from benchmark import runner

    task = get_task(task_name)
    cls = get_baseline(model)
    if not getattr(cls, "trains", False):
        raise ConfigError(f"learned2d: {model!r} does not train")
    on = reward_task or task.reward_task
    if on is None:
        raise ConfigError(f"task {task_name!r} names no data to train the learned2d model "
                          f"{model!r} on: pass --reward-checkpoint")
    rec = runner.run_one(data, on, model, seed, budget, device,
                         results_dir=results_dir, options=options)
    stem = results.result_filename(on, model, seed).removesuffix(".json")
    ckpt = Path(results_dir) / "models" / stem / "model.pt"
    if not ckpt.is_file():
        raise ConfigError(f"learned2d: training {model!r} on {on!r} wrote no "
                          f"checkpoint at {ckpt}")
    return {
        "checkpoint": str(ckpt), "task": on, "model": model, "seed": int(seed),
        "result": str(Path(results_dir) / f"{stem}.json"), "dataset": rec["dataset"],
        "auroc": rec["metrics"]["auroc"], "hard_auroc": rec["hard"]["metrics"]["auroc"],
        "fit_s": rec["timings"]["fit_s"],
    }


def _checkpoint_for(checkpoint: str | Path, furniture_id: str) -> Path:
    """The checkpoint of one furniture: the file itself, or ``<folder>/<furniture>.zip``."""
    path = Path(checkpoint)
    if path.is_dir():
        path = path / f"{furniture_id}.zip"
        if not path.is_file():
            raise ConfigError(f"checkpoint folder {checkpoint}: no {path.name} for {furniture_id}")
    elif not path.is_file():
        raise ConfigError(f"checkpoint {checkpoint}: no such file or folder")
    return path


def run_one(
    task_name: str,
    policy_name: str,
    seed: int,
    budget: Budget,
    device: str,
    *,
    assets: str | Path | None = None,
    furniture: list[str] | None = None,
    reward_kwargs: dict | None = None,
    episodes: int | None = None,
    results_dir: str | Path | None = results.DEFAULT_RESULTS,
    record_dir: str | Path | None = None,
    on_furniture=None,
    checkpoint: str | Path | None = None,
    reward_training: dict | None = None,
    options: dict[str, str] | None = None,
    furniture_seed: int = 0,
) -> dict:
    """Run a policy on an assembly task, score it, write the result.

    Parameters
    ----------
    furniture : list of str, optional
        Instead of the task's furniture (the split is then ``"custom"``).
    reward_kwargs : dict, optional
        Reward name -> options of that provider, e.g.
        ``{"learned2d": {"model": "silhouette"}}``; the policy's reward takes its own.
    episodes : int, optional
        Episodes per furniture (default: :data:`EPISODES` of the budget).
    record_dir : path, optional
        Write each furniture's first episode as MCAP under
        ``record_dir/<task>__<policy>__seed<k>/``.
    on_furniture : callable, optional
        ``on_furniture(furniture_id, episodes)`` after each furniture (progress).
    checkpoint : path, optional
        A policy that trains loads this instead (its ``load(path, make_env)``): a file,
        or a folder holding ``<furniture>.zip`` per furniture. Without it, a trained
        policy with ``save(path)`` is saved to
        ``<results_dir>/models/<task>__<policy>__seed<k>/<furniture>.zip``.
    reward_training : dict, optional
        What :func:`train_reward` returned for the ``learned2d`` checkpoint used (kept
        in the result's ``baseline_config.reward_training``).
    options : dict of str, optional
        Option values; those the policy declares (but ``checkpoint``, which is the
        ``checkpoint`` argument) go to its constructor.
    furniture_seed : int
        Version seed of procedural furniture ids (a build's ``version_seed``: the same id
        names other furniture under another seed); IKEA ids do not depend on it.

    Returns
    -------
    record : dict
    """
    # lazy: the environment (renderer, physics) only when an assembly task runs
    from benchmark.envs import ENV_ID, AssembleEnv, RecordEpisodes, load

    task = get_task(task_name)
    if getattr(task, "kind", "conformity") != "assembly":
        raise ConfigError(f"task {task_name!r} is not an assembly task")
    cls = get_baseline(policy_name)
    if not (isinstance(cls, type) and issubclass(cls, Policy)):
        raise ConfigError(f"baseline {policy_name!r} is not an assembly policy; "
                          f"task {task_name!r} needs one")
    ids = list(furniture) if furniture else list(task.furniture)
    split = task.split if not furniture or tuple(ids) == task.furniture else "custom"
    n_episodes = int(episodes) if episodes is not None else EPISODES.get(budget.name, 20)
    if n_episodes < 1:
        raise ConfigError(f"episodes must be at least 1, got {n_episodes}")
    root = assets_mod.resolve(assets, required=False)  # procedural ids need none
    timings = {"load_s": 0.0, "fit_s": 0.0, "episodes_s": 0.0}
    t0 = time.perf_counter()
    loaded = [load(fid, root, furniture_seed) for fid in ids]
    timings["load_s"] = time.perf_counter() - t0
    env_kwargs = dict(task.env_kwargs)
    rkw = dict((reward_kwargs or {}).get(cls.reward, {}))
    if cls.reward == "learned2d":
        rkw.setdefault("device", device)
        rkw.setdefault("seed", seed)
    # checkpoint is load()'s, not the constructor's
    policy_kwargs = option_kwargs(cls, options, exclude=("checkpoint",))
    rows: list[dict] = []
    step_s: list[float] = []
    configs = {}
    reward_config = None
    for f in loaded:
        policy = cls(seed=seed, budget=budget, device=device, **policy_kwargs)

        def make(_f=f, _policy=policy, **overrides):
            kw = {"reward": _policy.reward, "reward_kwargs": rkw, **env_kwargs,
                  "observe": _policy.observe, **overrides}
            return AssembleEnv(_f, **kw)

        saved = None
        if cls.trains and checkpoint is not None:
            if not hasattr(policy, "load"):
                raise ConfigError(f"policy {policy_name!r} takes no checkpoint")
            saved = _checkpoint_for(checkpoint, f.id)
            policy.load(saved, make)
            saved = str(saved)
        elif cls.trains:
            t0 = time.perf_counter()
            policy.fit(make)
            timings["fit_s"] += time.perf_counter() - t0
            if results_dir is not None and hasattr(policy, "save"):
                stem = results.result_filename(task_name, policy_name, seed).removesuffix(".json")
                rel = Path("models") / stem / f"{f.id}.zip"
                policy.save(Path(results_dir) / rel)
                saved = rel.as_posix()
        env = make()
        reward_config = env.rewarder.config()
        if record_dir is not None:
            env = RecordEpisodes(
                env, Path(record_dir) / results.result_filename(task_name, policy_name, seed)
                .removesuffix(".json"), episodes=[0],
                metadata={"task": task_name, "policy": policy_name, "seed": seed})
        t0 = time.perf_counter()
        mine = []
        for k in range(n_episodes):
            ep = _episode(env, policy, stable_seed("assembly", task_name, seed, f.id, k))
            step_s += ep.pop("step_s")
            mine.append({"furniture": f.id, "class": f.cls, "episode": k, **ep})
        env.close()
        timings["episodes_s"] += time.perf_counter() - t0
        rows += mine
        configs[f.id] = {"n_parts": f.n_parts, "n_actions": int(env.action_space.n),
                         **policy.config(), **({"checkpoint": saved} if saved else {})}
        if on_furniture is not None:
            on_furniture(f.id, mine)
    rep = report(rows, task=task_name, n_resamples=budget.bootstrap)
    for fid, c in configs.items():
        rep["per_furniture"][fid].update(n_parts=c["n_parts"], n_actions=c["n_actions"])
    timings["step_ms_median"] = float(np.median(step_s) * 1e3) if step_s else 0.0
    timings["total_s"] = timings["load_s"] + timings["fit_s"] + timings["episodes_s"]
    record = {
        "schema_version": results.SCHEMA_VERSION,
        "task": task_name,
        "task_kind": "assembly",
        "baseline": policy_name,
        "seed": int(seed),
        "split": split,
        "created": results.now_utc(),
        "dataset": {
            "name": DATASET_NAME, "version": ENV_ID.split("/")[-1],
            "fingerprint": fingerprint(loaded, env_kwargs),
            "path": None if root is None else str(root),
            "furniture": ids,
        },
        "budget": {**budget.to_dict(), "device": device, "episodes": n_episodes},
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "code_version": results.code_version(),
        "hardware": results.hardware(device),
        "baseline_config": {"per_furniture": configs, "reward_config": reward_config,
                            **({"reward_training": reward_training}
                               if reward_training and cls.reward == "learned2d" else {})},
        "env": {"id": ENV_ID, "reward": cls.reward, "reward_kwargs": rkw, **env_kwargs},
        **rep,
        "episodes": rows,
    }
    results.validate(record, f"<{policy_name} on {task_name}, seed {seed}>")
    if results_dir is not None:
        results.write_result(record, results_dir)
    return record
