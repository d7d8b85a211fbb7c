import json

import numpy as np
import pytest
import torch

from baselines.assemblerl2d import SETTINGS, AssembleRL2D, torch_seed_of, training
from benchmark import runner
from benchmark.budget import get_budget
from benchmark.cli import main
from benchmark.registry import get_baseline, get_task
from builder.errors import ConfigError, DatasetError

SMOKE = get_budget("smoke")


def _model(name, seed=0, **options):
    return get_baseline(name)(seed=seed, budget=SMOKE, device="cpu", options=options or None)


@pytest.fixture(scope="module")
def trained(tmp_path_factory, synthetic_root):
    """One smoke run of ``assemblerl2d-all`` through the runner, results written."""
    from benchmark.data import BenchmarkData

    out = tmp_path_factory.mktemp("nn-results")
    data = BenchmarkData(synthetic_root)
    rec = runner.run_one(data, "conformity", "assemblerl2d-all", 0, SMOKE, "cpu",
                         results_dir=out, predictions_dir=out / "predictions")
    return out, rec


def test_registered_variants():
    for name, enc, per_class in [("assemblerl2d", "ppfnet", True),
                                 ("assemblerl2d-all", "ppfnet", False),
                                 ("assemblerl2d-pointnet2", "pointnet2", True),
                                 ("assemblerl2d-pointnet2-all", "pointnet2", False)]:
        cls = get_baseline(name)
        assert issubclass(cls, AssembleRL2D) and cls.trains
        assert (cls.encoder, cls.per_class) == (enc, per_class)
        assert set(cls.options) == {"checkpoint", "resnet_weights", "point_weights",
                                    "pretrained", "pretrain_objective", "epochs",
                                    "pairs_per_epoch", "val_pairs", "train_pool", "lr_scale",
                                    "mismatch", "fusion", "augment",
                                    "drawing_crop"}
    assert torch_seed_of(0) == 8  # the thesis' seed


def test_same_seed_same_scores_and_no_global_rng(synthetic_data):
    task = get_task("conformity")
    train, test = task.pairs(synthetic_data, "train"), task.pairs(synthetic_data, "test")
    state = torch.random.get_rng_state()
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    runs = []
    for seed in (0, 0, 1):
        m = _model("assemblerl2d-all", seed)
        m.fit(train)
        curves = m.training_report()["curves"]["all"]
        curves = {k: v for k, v in curves.items() if k != "train_seconds"}
        runs.append((m.predict(test) if seed == 0 else None, curves))
    assert torch.equal(torch.random.get_rng_state(), state)  # global RNG untouched
    assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (
        threads, det)
    (s0, c0), (s1, c1), (_, c2) = runs
    assert s0.shape == (len(test),) and s0.dtype == np.float64
    assert ((s0 >= 0) & (s0 <= 1)).all()
    assert np.array_equal(s0, s1)
    assert c0 == c1
    assert c0["train_loss"] != c2["train_loss"]  # another seed trains another model


def test_per_class_models_and_routing(synthetic_data):
    task = get_task("conformity")
    train, test = task.pairs(synthetic_data, "train"), task.pairs(synthetic_data, "test")
    m = _model("assemblerl2d")
    m.fit(train)
    assert sorted(m.nets) == ["bookcase", "chair", "table"]
    rep = m.training_report()
    assert sorted(rep["curves"]) == ["bookcase", "chair", "table"]
    share = -(-SETTINGS["smoke"].pairs_per_epoch // 3)
    assert all(c["train_pairs"] == [share] for c in rep["curves"].values())
    # only the chair has validation furniture in the fixture
    assert rep["curves"]["chair"]["val_accuracy"][0] is not None
    assert rep["curves"]["table"]["val_accuracy"] == [None]
    s = m.predict(test)
    chair = (test.frame["class"] == "chair").to_numpy()
    alone = m.predict(test.subset(chair))
    assert np.array_equal(s[chair], alone)  # a pair's score depends on its class's model only
    del m.nets["table"]
    with pytest.raises(DatasetError, match="no model for class"):
        m.predict(test)


def test_pointnet2_variant_runs(synthetic_data):
    task = get_task("conformity")
    m = _model("assemblerl2d-pointnet2-all")
    m.fit(task.pairs(synthetic_data, "train"))
    s = m.predict(task.pairs(synthetic_data, "test"))
    assert np.isfinite(s).all() and m.config()["point_encoder"]["kind"] == "pointnet2"


def test_result_artifacts(trained):
    out, rec = trained
    stem = "conformity__assemblerl2d-all__seed0"
    assert rec["timings"]["train_pairs_per_s"] > 0
    t = rec["timings"]
    assert t["total_s"] == pytest.approx(
        t["load_s"] + t["fit_s"] + t["predict_s"] + t["metrics_s"], abs=1e-3)
    tr = rec["training"]
    assert tr["throughput"]["train_pairs"] == SETTINGS["smoke"].pairs_per_epoch
    assert 0 < tr["peak_rss_mb"] < 8192
    curves = json.loads((out / f"{stem}.curves.json").read_text())
    assert curves["curves"]["all"]["epoch"] == [1]
    assert set(curves["curves"]["all"]) >= {"train_loss", "train_accuracy", "val_loss",
                                            "val_accuracy"}
    card = (out / "models" / stem / "README.md").read_text()
    assert card.startswith("---\nlicense: mit") and "${" not in card
    assert "| chair |" in card and "pairs/s" in card and "> 95%" in card
    assert "| mismatched drawings | none (the dataset's pairs only" in card
    assert "the two features summed (the thesis), a 3-layer" in card
    assert "| image size | resize 37, centre crop 32 (the thesis" in card  # the frame, as drawn
    assert "| augmentation | RandomAffine(scale=(0.5, 1), shear=10, fill=white)" in card
    assert (out / "models" / stem / "model.pt").is_file()
    # the Hub reads the model-index: task, dataset name/version, this run's metric values
    hub = pytest.importorskip("huggingface_hub")
    results = hub.ModelCard(card).data.eval_results
    auroc = {r.metric_name: r.metric_value for r in results if r.metric_type == "roc_auc"}
    assert auroc == {
        f"auroc ({tier})": round(m["auroc"]["value"], 4)
        for tier, m in (("all pairs", rec["metrics"]), ("hard tier", rec["hard"]["metrics"]))
        if m["auroc"]["value"] is not None
    }
    assert "auroc (all pairs)" in auroc
    assert all(r.dataset_type == "assembly2d" and r.task_type == "other" for r in results)
    assert results[0].dataset_args["version"] == rec["dataset"]["version"]
    assert results[0].dataset_split == rec["split"] and results[0].dataset_config == rec["task"]
    cfg = rec["baseline_config"]
    assert cfg["torch_seed"] == 8 and cfg["settings"]["image_size"] == 32
    abl = rec["ablation"]["shuffled_drawing"]  # the same model, drawings shuffled per class
    assert 0 <= abl["auroc"]["value"] <= 1
    assert abl["drop"] == round(rec["metrics"]["auroc"]["value"] - abl["auroc"]["value"], 6)


def test_checkpoint_reuse_scores_the_same(trained, synthetic_root, tmp_path):
    from benchmark.data import BenchmarkData

    out, rec = trained
    ckpt = out / "models" / "conformity__assemblerl2d-all__seed0" / "model.pt"
    data = BenchmarkData(synthetic_root)
    again = runner.run_one(data, "conformity", "assemblerl2d-all", 0, SMOKE, "cpu",
                           results_dir=tmp_path, predictions_dir=tmp_path / "predictions",
                           options={"checkpoint": str(ckpt)})
    name = "conformity__assemblerl2d-all__seed0.csv"
    assert (tmp_path / "predictions" / name).read_text() == (
        out / "predictions" / name).read_text()
    assert again["metrics"] == rec["metrics"]
    assert again["training"]["checkpoint"] == str(ckpt)
    assert again["baseline_config"]["checkpoint"]["path"] == str(ckpt)
    assert not (tmp_path / "models" / "conformity__assemblerl2d-all__seed0" / "model.pt").exists()
    loaded = _model("assemblerl2d-all", 3)  # load(): the learned2d reward's hook
    loaded.load(ckpt)
    scores = loaded.predict(get_task("conformity").pairs(data, "test"))
    assert loaded.seed == 0 and (scores >= 0).all()
    saved = (out / "predictions" / name).read_text().splitlines()[1:]
    assert [float(line.split(",")[1]) for line in saved] == scores.tolist()
    with pytest.raises(ConfigError, match="run with --seeds 0"):
        _model("assemblerl2d-all", 1, checkpoint=str(ckpt)).fit(None)
    with pytest.raises(ConfigError, match="trained as 'assemblerl2d-all'"):
        _model("assemblerl2d", 0, checkpoint=str(ckpt)).fit(None)
    with pytest.raises(ConfigError, match="not an assemblerl2d checkpoint"):
        torch.save({"x": torch.zeros(1)}, tmp_path / "other.pt")
        _model("assemblerl2d-all", 0, checkpoint=str(tmp_path / "other.pt")).fit(None)


def test_options_are_checked(synthetic_root, tmp_path, capsys):
    with pytest.raises(ConfigError, match="takes no option 'nope'"):
        _model("assemblerl2d", nope="1")
    code = main(["evaluate", "--data", str(synthetic_root), "--baselines", "random",
                 "--checkpoint", "x.pt", "--results", str(tmp_path)])
    assert code == 2 and "no selected baseline takes it" in capsys.readouterr().err
    code = main(["evaluate", "--data", str(synthetic_root), "--baselines", "assemblerl2d",
                 "--option", "resnet_weights", "--results", str(tmp_path)])
    assert code == 2 and "expected name=value" in capsys.readouterr().err


def test_training_options_set_epochs_pairs_and_pool(synthetic_data, monkeypatch):
    cpu = get_budget("cpu")
    m = get_baseline("assemblerl2d")(budget=cpu)
    assert m.train_pairs_cap() == cpu.max_train_pairs and m.epochs == cpu.epochs
    m = get_baseline("assemblerl2d")(budget=cpu, options={
        "train_pool": "all", "epochs": "7", "pairs_per_epoch": "900", "val_pairs": "40"})
    assert m.train_pairs_cap() is None and m.epochs == 7
    assert (m.settings.pairs_per_epoch, m.settings.val_pairs) == (900, 40)
    assert m.config()["settings"]["train_pool"] == "all" and m.config()["epochs"] == 7
    assert m.config()["learning_rates"] == {"resnet18": 1e-4, "points": 1e-3, "mlp": 1e-4}
    fast = get_baseline("assemblerl2d")(budget=cpu, options={"lr_scale": "2.5"})
    assert fast.config()["learning_rates"] == pytest.approx(
        {"resnet18": 2.5e-4, "points": 2.5e-3, "mlp": 2.5e-4})
    assert m.settings.mismatch == 0.0
    assert get_baseline("assemblerl2d")(budget=cpu, options={"mismatch": "0.25"}).config()[
        "settings"]["mismatch"] == 0.25
    for bad in ({"epochs": "0"}, {"pairs_per_epoch": "x"}, {"train_pool": "some"},
                {"lr_scale": "0"}, {"lr_scale": "nan"}, {"lr_scale": "fast"},
                {"mismatch": "1"}, {"mismatch": "-0.1"}, {"mismatch": "some"},
                {"fusion": "product"}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            get_baseline("assemblerl2d")(budget=cpu, options=bad)
    # the options reach training: 2 epochs of 40 pairs, curves with a validation AUROC
    task = get_task("conformity")
    m = _model("assemblerl2d-all", epochs="2", pairs_per_epoch="40")
    m.fit(task.pairs(synthetic_data, "train"))
    c = m.training_report()["curves"]["all"]
    assert c["epoch"] == [1, 2] and c["train_pairs"] == [40, 40]
    assert len(c["val_auroc"]) == 2 and all(0 <= v <= 1 for v in c["val_auroc"])
    # the optimizer runs at the scaled rates
    seen = []
    real = training.make_optimizer
    monkeypatch.setattr(training, "make_optimizer",
                        lambda groups: seen.append([g["lr"] for g in groups]) or real(groups))
    _model("assemblerl2d-all", lr_scale="2").fit(task.pairs(synthetic_data, "train"))
    assert sorted(seen[0]) == pytest.approx([2e-4, 2e-4, 2e-3])


def test_training_updates_every_module_with_its_learning_rate(synthetic_data, monkeypatch):
    """Both branches and the head learn, at 1e-4 / 1e-3 / 1e-4, annealed linearly per epoch."""
    s = SETTINGS["smoke"]
    pairs = get_task("conformity").pairs(synthetic_data, "train")
    inputs = training.load_inputs(runner.cap_pairs(pairs, 16, np.random.default_rng(0)), s,
                                  cache=False)
    net = training.new_net("ppfnet", {"k": 8}, 8)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    lrs = []
    step = torch.optim.AdamW.step

    def spy(self, *a, **k):
        lrs.append({g["name"]: g["lr"] for g in self.param_groups})
        return step(self, *a, **k)

    monkeypatch.setattr(torch.optim.AdamW, "step", spy)
    with training.torch_context("cpu", 1):
        h = training.train_model(net, inputs, None, epochs=2, pairs_per_epoch=None,
                                 settings=s, torch_seed=8, device="cpu", label="t", log=False)
    assert h["lr_factor"] == [1.0, 0.5] and h["train_pairs"] == [len(inputs)] * 2
    per_epoch = -(-len(inputs) // s.batch_size)
    assert lrs[0] == {"resnet18": 1e-4, "points": 1e-3, "mlp": 1e-4}
    assert lrs[per_epoch] == {"resnet18": 5e-5, "points": 5e-4, "mlp": 5e-5}
    after = net.state_dict()
    for prefix in ("image.conv1", "image.layer4", "points.conv1", "points.pointnet", "head"):
        changed = [k for k in after if k.startswith(prefix) and after[k].is_floating_point()
                   and not torch.equal(after[k], before[k])]
        assert changed, f"{prefix} did not learn"


def test_leaderboard_draws_training(trained, tmp_path):
    out, rec = trained
    page = tmp_path / "lb.html"
    assert main(["leaderboard", "--format", "html", "--results", str(out),
                 "--out", str(page)]) == 0
    text = page.read_text()
    assert 'alt="training curves of assemblerl2d-all" src="data:image/png;base64,' in text
    assert "Per class, next to the thesis" in text and "&gt; 95%" in text
    assert "Shuffled-drawing ablation" in text
    rate = f"{rec['training']['throughput']['pairs_per_s']:.1f}"
    assert f"<td>{rate}</td>" in text


def test_evaluate_prints_throughput(trained, synthetic_root, tmp_path, capsys):
    out, _ = trained
    ckpt = out / "models" / "conformity__assemblerl2d-all__seed0" / "model.pt"
    code = main(["evaluate", "--data", str(synthetic_root), "--tasks", "conformity",
                 "--baselines", "assemblerl2d-all", "--budget", "smoke", "--device", "cpu",
                 "--checkpoint", str(ckpt), "--results", str(tmp_path)])
    assert code == 0
    cap = capsys.readouterr()
    assert "pairs/s on cpu" in cap.err and "train pairs/s" in cap.out
    assert (tmp_path / "models" / "conformity__assemblerl2d-all__seed0" / "README.md").is_file()


def test_inputs_line_up_with_pairs(synthetic_data):
    s = SETTINGS["smoke"]
    pairs = get_task("conformity").pairs(synthetic_data, "test")
    inputs = training.load_inputs(pairs, s, cache=True)
    assert len(inputs) == len(pairs) and inputs.views.shape[1:] == (1, 32, 32)
    for i in (0, 7, len(pairs) - 1):
        row = pairs.frame.iloc[i]
        img = synthetic_data.image(row["view_id"])
        want = training.models.prepare_views(img[None], s.image_size)[0]
        assert torch.equal(inputs.views[inputs.view_index[i]], want)
        pts, nrm = synthetic_data.clouds([row["state_id"]], normals=True)
        keep = training.point_subset(row["state_id"], pts.shape[1], s.n_points)
        assert torch.equal(inputs.points[inputs.state_index[i]], torch.from_numpy(pts[0, keep]))
        assert torch.equal(inputs.normals[inputs.state_index[i]], torch.from_numpy(nrm[0, keep]))
        assert inputs.labels[i] == row["label"] and inputs.classes[i] == row["class"]
    chair = inputs.classes == "chair"
    sub = inputs.take(chair)
    assert len(sub) == chair.sum() and sub.views is inputs.views


def test_mismatch_swaps_drawings_within_the_class(synthetic_data):
    """A swapped pair keeps its cloud, takes a drawing of another furniture of its class
    and becomes a negative; the draws come from the given generator alone."""
    s = SETTINGS["smoke"]
    inputs = training.load_inputs(get_task("conformity").pairs(synthetic_data, "train"), s,
                                  cache=False)
    idx = torch.arange(len(inputs))
    vi, si, y = inputs.view_index[idx], inputs.state_index[idx], inputs.labels[idx]
    state = torch.random.get_rng_state()
    out = [training.Mismatcher(inputs, rate, torch.Generator().manual_seed(3))(idx, vi, si, y)
           for rate in (0.5, 0.5, 0.0)]
    assert torch.equal(torch.random.get_rng_state(), state)
    (v1, y1), (v2, y2), (v0, y0) = out
    assert torch.equal(v1, v2) and torch.equal(y1, y2)  # same generator, same swaps
    assert torch.equal(v0, vi) and torch.equal(y0, y)  # rate 0: nothing swapped
    swapped = (v1 != vi).numpy()
    # at most about half: a draw of the cloud's own furniture (common with the few
    # synthetic furniture a class) is left as it was
    assert 0.1 < swapped.mean() < 0.6
    assert (y1[torch.from_numpy(swapped)] == 0).all()
    assert torch.equal(y1[torch.from_numpy(~swapped)], y[torch.from_numpy(~swapped)])
    vf, sf = inputs.view_furniture, inputs.state_furniture
    classes_of_view = {int(v): c for v, c in zip(inputs.view_index.tolist(), inputs.classes,
                                                 strict=True)}
    for i in np.flatnonzero(swapped):
        assert classes_of_view[int(v1[i])] == inputs.classes[i]  # same class
        assert vf[int(v1[i])] != sf[int(si[i])]  # another furniture's drawing


def test_mismatch_reaches_training(synthetic_data):
    """Swapped negatives change what trains (the loss), and the same seed repeats it."""
    train = get_task("conformity").pairs(synthetic_data, "train")
    losses = []
    for rate in ("0.5", "0.5", None):
        m = _model("assemblerl2d-all", **({"mismatch": rate} if rate else {}))
        m.fit(train)
        losses.append(m.training_report()["curves"]["all"]["train_loss"])
    assert losses[0] == losses[1] and losses[0] != losses[2]


def test_compare_fusion_sees_agreement_not_only_the_sum():
    """The thesis' head sees d + c only; ``compare`` also sees whether d and c agree."""
    from baselines import models

    g = torch.Generator().manual_seed(0)
    # whole numbers, so that the sums below are exact
    d, c = (torch.randint(1, 9, (2, 4, models.FEATURE_DIM), generator=g).float())
    d2, c2 = d + c - 1, torch.ones_like(c)  # the same sums, split otherwise
    for fusion, same in (("sum", True), ("compare", False)):
        net = training.new_net("ppfnet", {"k": 8}, 8, fusion=fusion).eval()
        with torch.no_grad():
            a, b = net.classify(d, c), net.classify(d2, c2)
        assert torch.equal(a, b) is same, fusion
    assert net.head[0].in_features == 2 * models.FEATURE_DIM
    with pytest.raises(ConfigError, match="fusion='product'"):
        models.ConformityNet(net.points, fusion="product")


def test_compare_fusion_trains_saves_and_reloads(synthetic_data, tmp_path):
    """``fusion=compare`` reaches the net, the record and the card; a checkpoint rebuilds it."""
    task = get_task("conformity")
    m = _model("assemblerl2d-all", fusion="compare")
    m.fit(task.pairs(synthetic_data, "train"))
    assert m.nets["all"].fusion == "compare"
    assert m.config()["settings"]["fusion"] == "compare"
    assert "product of the unit features, MLP 1024-128-128-1" in m.config()["model"]
    test = task.pairs(synthetic_data, "test")
    ckpt = m.save_checkpoint(tmp_path / "model.pt")
    loaded = _model("assemblerl2d-all")  # the default (sum) is replaced by the checkpoint's
    loaded.load(ckpt)
    assert loaded.settings.fusion == "compare"
    np.testing.assert_array_equal(loaded.predict(test), m.predict(test))


def test_augment_none_trains_on_the_drawings_as_scored(synthetic_data, monkeypatch):
    """``augment=none`` never calls the affine map; the default (the thesis) does."""
    from baselines import models

    calls = []
    real = models.augment
    monkeypatch.setattr(models, "augment", lambda v, p: calls.append(len(v)) or real(v, p))
    train = get_task("conformity").pairs(synthetic_data, "train")
    m = _model("assemblerl2d-all", augment="none")
    m.fit(train)
    assert calls == []
    assert m.config()["settings"]["augment"] == "none"
    assert "no augmentation" in m.config()["transforms"]
    _model("assemblerl2d-all").fit(train)
    assert sum(calls) > 0
    with pytest.raises(ConfigError, match="augment"):
        _model("assemblerl2d-all", augment="flip")


def test_content_crop_reaches_the_views_the_card_and_a_checkpoint(synthetic_root, tmp_path,
                                                                 monkeypatch):
    """``drawing_crop=content`` crops every drawing the net sees, training and scoring;
    the card says so (and ``augment=none``); a checkpoint's settings bring the crop back."""
    from baselines import models
    from benchmark.data import BenchmarkData

    seen = []
    real = models.crop_to_content
    monkeypatch.setattr(models, "crop_to_content", lambda im: seen.append(len(im)) or real(im))
    data = BenchmarkData(synthetic_root)
    rec = runner.run_one(data, "conformity", "assemblerl2d-all", 0, SMOKE, "cpu",
                         results_dir=tmp_path, options={"drawing_crop": "content",
                                                        "augment": "none"})
    assert seen and rec["baseline_config"]["settings"]["drawing_crop"] == "content"
    assert rec["baseline_config"]["transforms"].startswith("crop to the drawing's lines")
    assert "no augmentation" in rec["baseline_config"]["transforms"]
    folder = tmp_path / "models" / "conformity__assemblerl2d-all__seed0"
    card = (folder / "README.md").read_text()
    assert "| image size | each drawing cropped to a square around its lines" in card
    assert "| augmentation | none (option `augment=none`" in card
    loaded = _model("assemblerl2d-all")
    loaded.load(folder / "model.pt")
    assert loaded.settings.drawing_crop == "content"
    n = len(seen)
    test = get_task("conformity").pairs(data, "test")
    scores = loaded.predict(test)
    assert len(seen) > n  # the reloaded model cropped the test drawings too
    fresh = _model("assemblerl2d-all", drawing_crop="content", augment="none")
    fresh.fit(get_task("conformity").pairs(data, "train"))
    np.testing.assert_array_equal(fresh.predict(test), scores)  # same seed, same scores
