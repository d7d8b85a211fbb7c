"""viewmatch's listwise loss (``loss=listwise``) over the decisions of conformity-ranking."""

import math

import numpy as np
import pandas as pd
import pytest
import torch

import baselines.viewmatch  # noqa: F401 - registers 'viewmatch' before the entry point is installed
from baselines.viewmatch import ViewMatch
from baselines.viewmatch.ranking import decision_members, epoch_batches, listwise_loss
from benchmark.budget import get_budget
from benchmark.data import PairSet
from benchmark.registry import get_task
from builder.errors import ConfigError

SMOKE = get_budget("smoke")


def _frame(sizes_right_wrong):
    """A pair frame of decisions ``<F>/rank/<k>`` with the given (right, wrong) counts."""
    rows = []
    for k, (r, w) in enumerate(sizes_right_wrong):
        for j in range(r + w):
            rows.append({"pair_id": f"f/rank/{k:03d}/s{j:02d}", "label": int(j < r)})
    return pd.DataFrame(rows)


def test_listwise_loss_is_minus_log_the_softmax_mass_of_the_right_successors():
    logits = torch.tensor([2.0, 0.0, 1.0, 0.0, 3.0], requires_grad=True)
    labels = torch.tensor([1.0, 0.0, 0.0, 1.0, 0.0])
    decision = torch.tensor([0, 0, 0, 1, 1])
    loss, won, g = listwise_loss(logits, labels, decision)
    expect = (-math.log(math.exp(2) / (math.exp(2) + 1 + math.exp(1)))
              - math.log(1 / (1 + math.exp(3)))) / 2
    assert math.isclose(float(loss.detach()), expect, rel_tol=1e-6)
    assert (won, g) == (1, 2)  # decision 0 won (2 > 1), decision 1 lost (0 < 3)
    loss.backward()  # descent raises the right logits and lowers the wrong ones
    assert logits.grad[0] < 0 and logits.grad[3] < 0
    assert logits.grad[1] > 0 and logits.grad[2] > 0 and logits.grad[4] > 0
    # two right successors: the loss is of their summed mass, not of each
    two, _, _ = listwise_loss(torch.tensor([1.0, 1.0, 1.0]), torch.tensor([1.0, 1.0, 0.0]),
                              torch.tensor([0, 0, 0]))
    assert math.isclose(float(two), -math.log(2 / 3), rel_tol=1e-6)
    # large logits do not overflow
    big, won, _ = listwise_loss(torch.tensor([1000.0, 990.0]), torch.tensor([1.0, 0.0]),
                                torch.tensor([0, 0]))
    assert math.isfinite(float(big)) and won == 1


def test_decision_members_keeps_decisions_with_both_labels():
    f = _frame([(1, 3), (0, 2), (2, 0), (1, 1)])
    decisions, local = decision_members(f)
    assert [d.tolist() for d in decisions] == [[0, 1, 2, 3], [8, 9]]
    assert local.tolist() == [0] * 4 + [-1] * 4 + [1, 1]
    with pytest.raises(ConfigError, match="no decision with both"):
        decision_members(_frame([(0, 2), (2, 0)]))
    with pytest.raises(Exception, match="belongs to no decision"):
        decision_members(pd.DataFrame({"pair_id": ["f/pos/00001"], "label": [1]}))


def test_epoch_batches_hold_whole_decisions_seeded():
    f = _frame([(1, 4)] * 10 + [(2, 7)] * 5)
    members = decision_members(f)
    batches = epoch_batches(len(f), len(f), 12, torch.Generator().manual_seed(3), members)
    again = epoch_batches(len(f), len(f), 12, torch.Generator().manual_seed(3), members)
    assert [b.tolist() for b in batches] == [b.tolist() for b in again]
    whole = {tuple(d.tolist()) for d in members[0]}
    seen = []
    for b in batches:
        # consecutive runs of one decision, each a whole decision
        runs = np.split(b, np.flatnonzero(np.diff(members[1][b])) + 1)
        assert all(tuple(r.tolist()) in whole for r in runs)
        seen += [members[1][r[0]] for r in runs]
    assert sorted(seen) == list(range(15))  # every decision once
    assert all(len(b) >= 12 for b in batches[:-1])
    # per_epoch bounds the pairs taken (whole decisions: up to one decision over)
    few = epoch_batches(len(f), 20, 12, torch.Generator().manual_seed(3), members)
    assert 20 <= sum(len(b) for b in few) < 20 + 9
    # without decisions: a permutation cut in batches, as before
    plain = epoch_batches(10, 7, 3, torch.Generator().manual_seed(0))
    assert [len(b) for b in plain] == [3, 3, 1]
    assert plain[0].tolist() == torch.randperm(10, generator=torch.Generator().manual_seed(0)
                                               )[:3].tolist()


def _ranking_pairs(data, split="train", per=4, n=12):
    """Conformity pairs renamed into decisions of one positive and ``per - 1`` negatives."""
    pairs = get_task("conformity").pairs(data, split)
    y = pairs.labels
    pos, neg = np.flatnonzero(y == 1)[:n], np.flatnonzero(y == 0)[: n * (per - 1)]
    rows = []
    for k in range(n):
        for j, i in enumerate([pos[k], *neg[k * (per - 1):(k + 1) * (per - 1)]]):
            r = pairs.frame.iloc[i].to_dict()
            r["pair_id"] = f"x/rank/{k:03d}/{j:02d}"
            rows.append(r)
    return PairSet(data, pd.DataFrame(rows), task="conformity", split=split)


def test_listwise_training_reports_decisions_and_is_seeded(synthetic_data):
    train = _ranking_pairs(synthetic_data)
    opts = {"azimuth_step": "30", "loss": "listwise", "epochs": "2", "train_azimuths": "1"}
    a = ViewMatch(seed=0, budget=SMOKE, options=opts)
    a.fit(train)
    curves = a.training_report()["curves"]["viewmatch"]
    assert curves["epoch"] == [1, 2]
    # accuracy is per decision: a multiple of 1/12 (the 12 decisions)
    assert all(math.isclose(v * 12, round(v * 12)) for v in curves["train_accuracy"])
    # the conformity task's validation pairs hold no decisions: no decision curve
    assert curves["val_decision_win_rate"] == [None, None]
    assert a.config()["loss"].startswith("listwise")
    b = ViewMatch(seed=0, budget=SMOKE, options=opts)
    b.fit(train)
    test = get_task("conformity").pairs(synthetic_data, "test").subset(range(30))
    np.testing.assert_array_equal(a.predict(test), b.predict(test))
    with pytest.raises(ConfigError, match="loss"):
        ViewMatch(options={"loss": "hinge"})
    with pytest.raises(Exception, match="belongs to no decision"):
        ViewMatch(budget=SMOKE, options={"loss": "listwise"}).fit(
            get_task("conformity").pairs(synthetic_data, "train").subset(range(40)))


def test_listwise_validation_curve_scores_whole_decisions(synthetic_data, monkeypatch):
    train = _ranking_pairs(synthetic_data)
    val = _ranking_pairs(synthetic_data, "validation", n=6)
    monkeypatch.setattr(get_task("conformity"), "pairs",
                        lambda data, split: val if split in ("val", "validation") else train)
    m = ViewMatch(seed=0, budget=SMOKE, options={"azimuth_step": "30", "loss": "listwise",
                                                 "epochs": "1"})
    m.fit(train)
    (rate,) = m.training_report()["curves"]["viewmatch"]["val_decision_win_rate"]
    assert rate is not None and math.isclose(rate * 6, round(rate * 6), abs_tol=1e-3)


def test_init_starts_from_a_checkpoint_of_the_same_architecture(synthetic_data, tmp_path):
    train = _ranking_pairs(synthetic_data)
    m = ViewMatch(seed=0, budget=SMOKE, options={"azimuth_step": "30", "epochs": "1"})
    m.fit(train)
    path = m.save_checkpoint(tmp_path / "model.pt")
    warm = ViewMatch(seed=1, budget=SMOKE, options={"init": str(path)})
    net = warm._start_net(warm.settings)
    for k, v in m.net.state_dict().items():
        assert torch.equal(net.state_dict()[k], v)
    assert warm.initialized_from["path"] == str(path)
    fresh = ViewMatch(seed=1, budget=SMOKE)._start_net(warm.settings)
    assert any(not torch.equal(fresh.state_dict()[k], v) for k, v in m.net.state_dict().items())
    other = ViewMatch(seed=0, budget=get_budget("cpu"), options={"init": str(path)})
    with pytest.raises(ConfigError, match="width"):  # smoke's width 8, cpu's 12
        other._start_net(other.settings)
    lr = ViewMatch(budget=SMOKE, options={"lr": "5e-4"})
    assert lr.settings.lr == 5e-4 and lr.config()["lr"] == 5e-4
    for bad in ("0", "x", "2"):
        with pytest.raises(ConfigError, match="lr"):
            ViewMatch(options={"lr": bad})


def test_model_card_says_where_a_listwise_model_started(synthetic_data, tmp_path):
    from baselines.viewmatch.model_card import write_model_card

    train = _ranking_pairs(synthetic_data)
    base = ViewMatch(seed=0, budget=SMOKE, options={"azimuth_step": "30", "epochs": "1"})
    base.fit(train)
    path = base.save_checkpoint(tmp_path / "base.pt")
    m = ViewMatch(seed=0, budget=SMOKE, options={"azimuth_step": "30", "epochs": "1",
                                                 "loss": "listwise", "init": str(path)})
    m.fit(train)
    assert m.training_report()["initialized_from"]["path"] == str(path)
    assert m.config()["init"] == str(path)
    card = write_model_card(tmp_path / "README.md", m, {}, tmp_path / "m.pt").read_text()
    assert f"initialized from `{path}`" in card
    assert "Decisions won on validation" in card and "listwise" in card
    plain = write_model_card(tmp_path / "plain.md", base, {}, tmp_path / "b.pt").read_text()
    assert "initialized from" not in plain and "Decisions won" not in plain
