"""Contract checks run over every registered baseline and policy, in the manner of
scikit-learn's estimator checks: a new entry point gets them without writing a test.

Per conformity baseline: it fits (when it trains) and predicts on the synthetic
dataset (a privileged one, or one that trains on meshes, on the smoke build), its scores are a
finite ``(n,)`` array in [0, 1], its result record passes the results schema, and the
same seed gives the same scores. Per policy: it acts on a procedural furniture (no
assets needed) with valid actions only, its record passes the schema, and the same
seed gives the same episodes. Trained and privileged ones are marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmark import assembly_tasks, runner
from benchmark.budget import get_budget
from benchmark.interfaces import Baseline, Policy
from benchmark.registry import BASELINES, NAME_RE
from benchmark.results import validate

SMOKE = get_budget("smoke")
FID = "table_proc_0001"  # procedural: the policies' checks need no assets


def _params(kind: type):
    out = []
    for name in BASELINES.names():
        cls = BASELINES.get(name)
        if issubclass(cls, kind):
            slow = cls.trains or getattr(cls, "privileged", False)
            out.append(pytest.param(name, marks=[pytest.mark.slow] if slow else [], id=name))
    return out


def test_every_entry_is_a_well_formed_class():
    names = BASELINES.names()
    assert {"random", "silhouette", "assemblerl2d", "random-policy", "ppo-oracle3d"} <= set(names)
    for name in names:
        cls = BASELINES.get(name)
        assert issubclass(cls, (Baseline, Policy)), name
        assert cls.name == name and NAME_RE.match(name)
        assert cls.description.strip(), f"{name}: no description for the leaderboard"
        assert isinstance(cls.trains, bool)
        assert cls.task_kind == ("assembly" if issubclass(cls, Policy) else "conformity")
        if issubclass(cls, Baseline):
            assert all(isinstance(v, str) and v for v in cls.options.values()), name


@pytest.mark.parametrize("name", _params(Baseline))
def test_conformity_baseline_contract(name, synthetic_data, request, tmp_path):
    task = "conformity"
    cls = BASELINES.get(name)
    if getattr(cls, "privileged", False) or getattr(cls, "trains_on_meshes", False):
        # it reads what the synthetic data lacks (meshes): a real build
        from benchmark.data import BenchmarkData

        synthetic_data = BenchmarkData(request.getfixturevalue("smoke_dataset"))
    rec = runner.run_one(synthetic_data, task, name, 0, SMOKE, "cpu", results_dir=tmp_path,
                         predictions_dir=tmp_path / "predictions")
    validate(rec, name)
    assert rec["baseline"] == name and rec["task"] == task and rec["seed"] == 0
    scores = np.loadtxt(tmp_path / "predictions" / f"{task}__{name}__seed0.csv", delimiter=",",
                        skiprows=1, usecols=1)
    assert scores.ndim == 1 and np.isfinite(scores).all()
    assert ((scores >= 0) & (scores <= 1)).all()
    again = runner.run_one(synthetic_data, task, name, 0, SMOKE, "cpu", results_dir=None)
    assert again["metrics"] == rec["metrics"], f"{name}: same seed, different metrics"


@pytest.mark.parametrize("name", _params(Policy))
def test_policy_contract(name, tmp_path):
    rec = assembly_tasks.run_one("assembly-thesis", name, 0, SMOKE, "cpu", furniture=[FID],
                                 episodes=2, results_dir=tmp_path)
    validate(rec, name)
    assert rec["baseline"] == name and rec["metrics"]["n_episodes"] == 2
    assert rec["metrics"]["invalid_rate"]["value"] == 0.0, f"{name}: took a masked action"
    again = assembly_tasks.run_one("assembly-thesis", name, 0, SMOKE, "cpu", furniture=[FID],
                                   episodes=2, results_dir=None)
    assert again["episodes"] == rec["episodes"], f"{name}: same seed, different episodes"
