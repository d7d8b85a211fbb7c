import numpy as np
import torch

from baselines import pretrain
from baselines.assemblerl2d import pretraining
from benchmark.budget import get_budget
from benchmark.registry import get_baseline, get_task


def test_labels_come_from_training_furniture_only(synthetic_data):
    views, labels, sizes = pretraining.drawing_labels(synthetic_data)
    v = synthetic_data.views.set_index("view_id")
    assert (v.loc[views, "split"] == "train").all() and len(views) > 0
    assert set(labels) == {"class", "azimuth", "parts"}
    assert labels["azimuth"].max() < pretraining.AZIMUTH_BINS
    assert sizes["classes"] == sorted(v.loc[views, "class"].unique())
    states, cl, _ = pretraining.cloud_labels(synthetic_data)
    s = synthetic_data.states.set_index("state_id")
    assert (s.loc[states, "split"] == "train").all()
    assert set(cl) == {"class", "placed"} and cl["placed"].max() < pretraining.COUNT_BINS
    assert len(np.unique(cl["placed"])) > 1  # incomplete states differ from complete ones


def test_pretrain_command_caches_by_fingerprint_and_is_deterministic(synthetic_root, tmp_path,
                                                                       capsys):
    argv = ["--data", str(synthetic_root), "--budget", "smoke", "--threads", "1"]
    assert pretrain.main([*argv, "--out", str(tmp_path / "a")]) == 0
    assert "wrote" in capsys.readouterr().err
    files = sorted((tmp_path / "a").rglob("*.pt"))
    assert len(files) == 2 and all(f.with_name(f.stem + ".README.md").is_file() for f in files)
    assert pretrain.main([*argv, "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err.count("cached") == 2
    assert pretrain.main([*argv, "--out", str(tmp_path / "b")]) == 0
    for f in files:
        a = torch.load(f, weights_only=True)
        b = torch.load(tmp_path / "b" / f.relative_to(tmp_path / "a"), weights_only=True)
        assert a["split"] == "train" and f.parent.name == a["dataset"]["fingerprint"][:16]
        assert all(torch.equal(v, b["state_dict"][k]) for k, v in a["state_dict"].items())


def test_baseline_starts_from_own_pretraining(synthetic_data, tmp_path, monkeypatch):
    monkeypatch.setenv("ASSEMBLY2D_PRETRAINED", str(tmp_path))
    cls = get_baseline("assemblerl2d-all")
    m = cls(seed=0, budget=get_budget("smoke"), options={"pretrained": "auto"})
    seen = {}
    from baselines.assemblerl2d import training

    train_model = training.train_model

    def spy(net, *a, **k):  # the weights the training starts from
        seen["image"] = {k_: v.clone() for k_, v in net.image.state_dict().items()}
        return train_model(net, *a, **k)

    monkeypatch.setattr(training, "train_model", spy)
    m.fit(get_task("conformity").pairs(synthetic_data, "train"))
    pre = m.training_report()["pretraining"]
    assert pre["source"] == "own" and pre["cached"] == {"resnet_weights": False,
                                                        "point_weights": False}
    blob = torch.load(pre["resnet_weights"], weights_only=True)
    assert all(torch.equal(seen["image"][k], v) for k, v in blob["state_dict"].items())
    assert m.config()["resnet_weights"]["path"] == pre["resnet_weights"]
    # smoke default: no pretraining
    plain = cls(seed=0, budget=get_budget("smoke"))
    assert plain._pretrain(get_task("conformity").pairs(synthetic_data, "train")) == {
        "source": "none"}


def test_pairing_examples_are_complete_training_furniture(synthetic_data):
    from baselines.assemblerl2d import pairing

    fids, classes, states, views = pairing.pairing_examples(synthetic_data, "train", 4)
    st = synthetic_data.states.set_index("state_id")
    assert (st.loc[states, "kind"] == "complete").all()
    assert (st.loc[states, "split"] == "train").all()
    assert list(st.loc[states, "furniture_id"]) == list(fids) == sorted(fids)
    v = synthetic_data.views.set_index("view_id")
    assert views.shape == (len(fids), 4)
    for f, row in zip(fids, views, strict=True):
        assert (v.loc[list(row), "furniture_id"] == f).all()
    again = pairing.pairing_examples(synthetic_data, "train", 4)
    assert (again[3] == views).all()


def test_contrastive_loss_hand_computed():
    from baselines.assemblerl2d.pairing import contrastive_loss

    d = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    c = torch.tensor([[3.0, 0.0], [1.0, 1.0]])
    loss, logits = contrastive_loss(d, c, torch.tensor(0.0))
    cos = torch.tensor([[1.0, 2 ** -0.5], [0.0, 2 ** -0.5]])
    torch.testing.assert_close(logits, cos)
    rows = -torch.log_softmax(cos, 1).diagonal().mean()
    cols = -torch.log_softmax(cos.T, 1).diagonal().mean()
    torch.testing.assert_close(loss, (rows + cols) / 2)


def test_pairing_pretraining_is_seeded_starts_from_the_labels_and_is_recorded(
        synthetic_root, synthetic_data, tmp_path, monkeypatch, capsys):
    argv = ["--data", str(synthetic_root), "--budget", "smoke", "--threads", "1"]
    assert pretrain.main([*argv, "--out", str(tmp_path / "a"), "--objective", "pairing"]) == 0
    files = sorted((tmp_path / "a").rglob("*-pairing-*.pt"))
    assert len(files) == 2 and all(f.with_name(f.stem + ".README.md").is_file() for f in files)
    assert pretrain.main([*argv, "--out", str(tmp_path / "b"), "--objective", "pairing"]) == 0
    for f in files:
        a = torch.load(f, weights_only=True)
        b = torch.load(tmp_path / "b" / f.relative_to(tmp_path / "a"), weights_only=True)
        assert all(torch.equal(v, b["state_dict"][k]) for k, v in a["state_dict"].items())
        assert a["objective"] == "pairing" and a["split"] == "train"
        start = torch.load(a["start"]["resnet_weights" if "resnet" in f.name else
                                      "point_weights"], weights_only=True)
        assert start.get("objective", "labels") == "labels"  # the first stage's
        # trained from there: the weights moved
        assert any(not torch.equal(v, start["state_dict"][k]) for k, v in a["state_dict"].items()
                   if v.is_floating_point())
        assert "pairing" in f.with_name(f.stem + ".README.md").read_text()
        curves = a["curves"]
        assert len(curves["val_top1"]) == len(curves["epoch"]) == 1
        assert 0 <= curves["val_top1"][0] <= 1 and 0 < curves["val_chance"][0] <= 1
    capsys.readouterr()
    assert pretrain.main(["--modelnet40", str(tmp_path), "--objective", "pairing"]) == 2
    assert "needs --data" in capsys.readouterr().err
    # the baseline: the option picks the pairing checkpoints and the record says so
    monkeypatch.setenv("ASSEMBLY2D_PRETRAINED", str(tmp_path / "a"))
    cls = get_baseline("assemblerl2d-all")
    m = cls(seed=0, budget=get_budget("smoke"),
            options={"pretrained": "auto", "pretrain_objective": "pairing"})
    info = m._pretrain(get_task("conformity").pairs(synthetic_data, "train"))
    assert info["objective"] == "pairing" and info["cached"] == {"resnet_weights": True,
                                                                "point_weights": True}
    assert "-pairing-" in info["resnet_weights"] and "-pairing-" in info["point_weights"]


def test_pretrain_objective_option_is_checked():
    import pytest

    from builder.errors import ConfigError

    cls = get_baseline("assemblerl2d")
    with pytest.raises(ConfigError, match="pretrain_objective=design"):
        cls(seed=0, budget=get_budget("smoke"), options={"pretrain_objective": "design"})
    m = cls(seed=0, budget=get_budget("smoke"),
            options={"pretrained": "none", "pretrain_objective": "pairing"})
    with pytest.raises(ConfigError, match="pretrained=none"):
        m._pretrain(None)


def test_model_card_says_which_pretraining():
    from baselines.assemblerl2d.model_card import _pretraining_line

    own = {"source": "own", "objective": "pairing",
           "dataset": {"name": "assembly2d", "version": "2.3.0"}}
    assert "assembly2d 2.3.0" in _pretraining_line(own) and "`pairing`" in _pretraining_line(own)
    assert "`labels`" in _pretraining_line({**own, "objective": "labels"})
    assert "given" in _pretraining_line({"source": "given"})
    assert _pretraining_line(None) == _pretraining_line({"source": "none"}) == "none"


def test_cache_key_follows_each_stage_s_constants(synthetic_data, tmp_path, monkeypatch):
    """A checkpoint made with other stage constants is never reused: the constants are
    part of the file name."""
    from baselines.assemblerl2d import SETTINGS, pairing, pretraining

    s = SETTINGS["smoke"]
    args = (synthetic_data, s, "smoke", "ppfnet", {"k": s.knn})
    both = ("resnet_weights", "point_weights")
    a = pretraining.ensure_pretrained(*args, threads=1, root=tmp_path, objective="pairing")
    again = pretraining.ensure_pretrained(*args, threads=1, root=tmp_path, objective="pairing")
    assert again["cached"] == dict.fromkeys(both, True)
    assert [again[k] for k in both] == [a[k] for k in both]
    monkeypatch.setattr(pairing, "INIT_TEMPERATURE", 0.1)  # the second stage's constant
    b = pretraining.ensure_pretrained(*args, threads=1, root=tmp_path, objective="pairing")
    assert b["cached"] == dict.fromkeys(both, False)
    assert all(b[k] != a[k] for k in both)
    labels = pretraining.ensure_pretrained(*args, threads=1, root=tmp_path)
    assert labels["cached"] == dict.fromkeys(both, True)  # the first stage's are kept
    monkeypatch.setattr(pretraining, "AZIMUTH_BINS", 8)  # the first stage's constant
    c = pretraining.ensure_pretrained(*args, threads=1, root=tmp_path)
    assert c["cached"] == dict.fromkeys(both, False)
    assert all(c[k] != labels[k] for k in both)


def test_content_crop_is_its_own_pretraining(synthetic_data, tmp_path):
    """The drawing stages under ``drawing_crop=content`` are never the frame's files; the
    label-stage point encoder, which sees no drawing, is shared."""
    from dataclasses import replace

    import torch

    from baselines.assemblerl2d import SETTINGS, pretraining

    s = SETTINGS["smoke"]
    content = replace(s, drawing_crop="content")
    kw = {"threads": 1, "root": tmp_path}
    frame = pretraining.ensure_pretrained(synthetic_data, s, "smoke", "ppfnet", {"k": s.knn}, **kw)
    crop = pretraining.ensure_pretrained(synthetic_data, content, "smoke", "ppfnet",
                                         {"k": s.knn}, **kw)
    assert crop["cached"] == {"resnet_weights": False, "point_weights": True}
    assert crop["resnet_weights"] != frame["resnet_weights"]
    assert crop["point_weights"] == frame["point_weights"]
    assert torch.load(crop["resnet_weights"], weights_only=False)["drawing_crop"] == "content"
    paired = pretraining.ensure_pretrained(synthetic_data, content, "smoke", "ppfnet",
                                           {"k": s.knn}, objective="pairing", **kw)
    frame_paired = pretraining.ensure_pretrained(synthetic_data, s, "smoke", "ppfnet",
                                                 {"k": s.knn}, objective="pairing", **kw)
    assert paired["point_weights"] != frame_paired["point_weights"]  # trained beside the crop
