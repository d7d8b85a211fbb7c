import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

import baselines.viewmatch  # noqa: F401 - registers 'viewmatch' before the entry point is installed
from baselines.viewmatch import SETTINGS, ViewMatch
from baselines.viewmatch.net import ViewMatchNet
from baselines.viewmatch.render import Splatter, drawing_input
from benchmark import runner
from benchmark.budget import get_budget
from benchmark.registry import get_baseline, get_task
from builder import camera
from builder.errors import ConfigError

SMOKE = get_budget("smoke")
SMOKE_SETTINGS = SETTINGS["smoke"]


def _small(pairs, n=96):
    """The first ``n`` pairs of each label: a training set of a few batches."""
    labels = pairs.labels
    idx = np.concatenate([np.flatnonzero(labels == 1)[: n // 2],
                          np.flatnonzero(labels == 0)[: n // 2]])
    return pairs.subset(np.sort(idx))


def _fitted(data, seed=0, **options):
    task = get_task("conformity")
    m = ViewMatch(seed=seed, budget=SMOKE, options={"azimuth_step": "30", **options})
    m.fit(_small(task.pairs(data, "train")))
    return m


# --------------------------------------------------------------------- inputs
def test_splat_hand_computed():
    """Two points on the ray through the image centre: the nearer one wins the pixel."""
    sp = Splatter(64)
    eye = camera.Camera(0.0).eye
    toward = eye / np.linalg.norm(eye)
    pts = np.stack([np.zeros(3), 0.1 * toward]).astype(np.float32)[None]  # origin, nearer
    nrm = np.stack([-toward, toward]).astype(np.float32)[None]
    img = sp.splat(torch.from_numpy(pts), torch.from_numpy(nrm), np.array([[0]]))
    assert img.shape == (1, 1, 5, 64, 64)
    img = img[0, 0].numpy()
    # the camera looks at the origin: it projects to the centre, pixel (32, 32)
    assert img[0].sum() == 1.0 and img[0, 32, 32] == 1.0
    expect_depth = (camera.DISTANCE - 0.1 - camera.DISTANCE) / camera.BOUND_RADIUS
    assert img[1, 32, 32] == pytest.approx(expect_depth, abs=1e-5)
    # its normal faces the camera: camera frame (0, 0, -1) (z is forward)
    np.testing.assert_allclose(img[2:, 32, 32], [0.0, 0.0, -1.0], atol=1e-6)
    assert np.count_nonzero(img) == 3  # mask, depth, n_z; everything else empty


def test_splat_matches_the_camera_and_order():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.25, 0.25, (1, 200, 3)).astype(np.float32)
    nrm = rng.normal(size=(1, 200, 3)).astype(np.float32)
    sp = Splatter(64)
    img = sp.splat(torch.from_numpy(pts), torch.from_numpy(nrm), np.array([[0, 37]]))
    for j, az in enumerate((0, 37)):
        uv, _ = camera.Camera(float(az)).project(pts[0].astype(np.float64))
        px = np.floor(uv * 64 / camera.SIZE).astype(int)
        expect = np.zeros((64, 64))
        expect[px[:, 1], px[:, 0]] = 1
        np.testing.assert_array_equal(img[0, j, 0].numpy(), expect)
    perm = rng.permutation(200)
    again = sp.splat(torch.from_numpy(pts[:, perm]), torch.from_numpy(nrm[:, perm]),
                     np.array([[0, 37]]))
    torch.testing.assert_close(img, again, rtol=0, atol=0)  # z-buffer: order-independent


def test_splat_batches_clouds_and_breaks_depth_ties_by_index():
    """Each cloud of a batch is splatted as if alone; of two points at the same depth in
    one pixel the lower index wins."""
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.25, 0.25, (3, 300, 3)).astype(np.float32)
    nrm = rng.normal(size=(3, 300, 3)).astype(np.float32)
    az = np.array([[0, 90], [37, 200], [350, 5]])
    sp = Splatter(32)
    img = sp.splat(torch.from_numpy(pts), torch.from_numpy(nrm), az)
    for i in range(3):
        alone = sp.splat(torch.from_numpy(pts[i : i + 1]), torch.from_numpy(nrm[i : i + 1]),
                         az[i : i + 1])
        torch.testing.assert_close(img[i : i + 1], alone, rtol=0, atol=1e-7)
    twin = np.stack([pts[0, 0], pts[0, 0]])[None]  # one place, two normals
    tn = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], np.float32)[None]
    one = sp.splat(torch.from_numpy(twin), torch.from_numpy(tn), np.array([[0]]))[0, 0]
    first = sp.splat(torch.from_numpy(twin[:, :1]), torch.from_numpy(tn[:, :1]),
                     np.array([[0]]))[0, 0]
    torch.testing.assert_close(one, first, rtol=0, atol=0)
    # the depth order holds past the camera too (negative z: sign-magnitude float bits)
    eye = camera.Camera(0.0).eye
    behind = np.stack([2.0 * eye, 3.0 * eye]).astype(np.float32)[None]
    img = sp.splat(torch.from_numpy(behind), torch.from_numpy(tn), np.array([[0]]))[0, 0]
    lit = img[0].nonzero()
    assert len(lit) == 1 and img[2:, lit[0, 0], lit[0, 1]].tolist() != [0.0, 0.0, 0.0]
    far = sp.splat(torch.from_numpy(behind[:, 1:]), torch.from_numpy(tn[:, 1:]),
                   np.array([[0]]))[0, 0]
    torch.testing.assert_close(img, far, rtol=0, atol=0)  # z = -2 d beats z = -d


def test_drawing_input_pools_ink():
    image = np.full((256, 256), 255, np.uint8)
    image[5, 9] = 0
    x = drawing_input(image, 64)
    assert x.shape == (2, 64, 64) and x.dtype == np.float32
    assert x[0, 1, 2] == 1.0 and x[1, 1, 2] == pytest.approx(1 / 16)
    assert np.count_nonzero(x) == 2


def test_net_shapes_and_pooling():
    net = ViewMatchNet(width=4, pooling="attention").eval()
    d, s = torch.rand(3, 2, 64, 64), torch.rand(3, 5, 5, 64, 64)
    with torch.no_grad():
        maps = net.projection(s.flatten(0, 1))
        assert maps.shape == (15, 16, 8, 8)
        per = net.compare(net.drawing(d), maps.reshape(3, 5, 16, 8, 8))
        assert per.shape == (3, 5)
        pooled = net(d, s)
    assert pooled.shape == (3,)
    assert ((pooled <= per.max(1).values + 1e-6) & (pooled >= per.min(1).values - 1e-6)).all()
    with pytest.raises(ValueError):
        ViewMatchNet(pooling="mean")


# --------------------------------------------------------------- the baseline
def test_registered_and_options():
    cls = get_baseline("viewmatch")
    assert cls is ViewMatch and cls.trains
    assert set(cls.options) == {"checkpoint", "azimuth_step", "coarse_step", "epochs",
                                "pairs_per_epoch", "train_pool", "train_azimuths", "loss", "init",
                                "lr"}
    assert set(SETTINGS) == {"smoke", "cpu", "full"}
    for opt in ("azimuth_step", "epochs", "pairs_per_epoch", "train_azimuths"):
        with pytest.raises(ConfigError, match=opt):
            ViewMatch(options={opt: "0"})
    assert ViewMatch(budget=SMOKE, options={"epochs": "3"}).epochs == 3
    assert ViewMatch(budget=SMOKE).epochs == SMOKE.epochs


def test_train_azimuths_option_sets_the_views_of_each_training_pair(synthetic_data,
                                                                      monkeypatch):
    """``train_azimuths=1``: each training pair is splatted at its drawing's own azimuth
    only (the default smoke settings: the own one and 2 others)."""
    train = _small(get_task("conformity").pairs(synthetic_data, "train"), 64)
    az_of = dict(zip(synthetic_data.views["view_id"], synthetic_data.views["azimuth"],
                     strict=True))
    own = {int(az_of[v]) for v in train.frame["view_id"]}
    for k in (1, 3):
        seen = []
        real = Splatter.splat

        def spy(self, points, normals, azimuths, seen=seen, real=real):
            seen.append(np.array(azimuths))
            return real(self, points, normals, azimuths)

        monkeypatch.setattr(Splatter, "splat", spy)
        m = ViewMatch(budget=SMOKE, options={"azimuth_step": "30", "train_azimuths": str(k),
                                             "epochs": "1"})
        m.fit(train)
        monkeypatch.undo()
        batches = [a for a in seen if a.shape[0] == SMOKE_SETTINGS.batch_size]
        assert batches and all(a.shape[1] == k for a in batches)
        assert {int(v) for a in batches for v in a[:, 0]} <= own
        assert m.config()["settings"]["train_azimuths"] == k


class _Redrawing:
    """Data that can draw fresh clouds (as ``OwnStatesData``): draw ``k`` is the stored
    cloud shifted by ``k``; every call is noted."""

    def __init__(self, data):
        self._data, self.calls = data, []

    def __getattr__(self, name):
        return getattr(self._data, name)

    def resampled_clouds(self, state_ids, draw):
        self.calls.append((len(state_ids), draw))
        p, q = self._data.clouds(list(state_ids), normals=True, cache=False)
        return np.asarray(p, np.float32) + np.float32(draw), np.asarray(q, np.float32)


def test_training_redraws_the_clouds_each_epoch_where_the_data_can(synthetic_data):
    from benchmark.data import PairSet

    train = _small(get_task("conformity").pairs(synthetic_data, "train"))
    fitted = {}
    for redraw in (True, False):
        data = _Redrawing(synthetic_data)
        pairs = PairSet(data, train.frame, task=train.task, split=train.split)
        m = ViewMatch(seed=0, budget=SMOKE, options={"azimuth_step": "30", "epochs": "3"})
        m.settings = replace(m.settings, resample_clouds=redraw)
        m.fit(pairs)
        n_states = train.frame["state_id"].nunique()
        assert data.calls == ([(n_states, 1), (n_states, 2)] if redraw else [])
        assert m.training_report()["clouds"].startswith("a fresh draw" if redraw else "the stored")
        assert m.training_report()["curves"]["viewmatch"]["epoch"] == [1, 2, 3]
        fitted[redraw] = m
    # the drawn clouds are what it trained on: other weights than on the stored clouds
    a, b = (fitted[k].net.state_dict() for k in (True, False))
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_same_seed_same_scores(synthetic_data):
    test = get_task("conformity").pairs(synthetic_data, "test").subset(range(60))
    state = torch.random.get_rng_state()
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    a, b, c = (_fitted(synthetic_data, seed) for seed in (0, 0, 1))
    sa, sb, sc = a.predict(test), b.predict(test), c.predict(test)
    assert torch.equal(torch.random.get_rng_state(), state)  # global RNG untouched
    assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (
        threads, det)
    assert sa.shape == (len(test),) and sa.dtype == np.float64
    assert ((sa >= 0) & (sa <= 1)).all()
    np.testing.assert_array_equal(sa, sb)
    assert not np.array_equal(sa, sc)
    curves = a.training_report()["curves"]["viewmatch"]
    assert curves["epoch"] == [1] and len(curves["val_auroc"]) == 1
    assert a.training_report()["throughput"]["train_pairs"] == 96


def test_per_azimuth_logits_pool_to_the_score(synthetic_data):
    test = get_task("conformity").pairs(synthetic_data, "test").subset(range(20))
    m = _fitted(synthetic_data)
    logits, az = m.azimuth_logits(test)
    np.testing.assert_array_equal(az, synthetic_data.azimuths("test")[::30])
    assert logits.shape == (20, len(az))
    np.testing.assert_allclose(m.predict(test), 1 / (1 + np.exp(-logits.max(1))), rtol=1e-6)


def test_checkpoint_round_trip(synthetic_data, tmp_path):
    test = get_task("conformity").pairs(synthetic_data, "test").subset(range(40))
    m = _fitted(synthetic_data)
    path = m.save_checkpoint(tmp_path / "model.pt")
    expect = m.predict(test)
    via_option = ViewMatch(seed=0, budget=SMOKE,
                           options={"checkpoint": str(path), "azimuth_step": "30"})
    via_option.fit(test)  # loads, does not train
    np.testing.assert_array_equal(via_option.predict(test), expect)
    via_load = ViewMatch(seed=5, options={"azimuth_step": "30"})  # load() adopts the seed
    via_load.load(path)
    assert via_load.seed == 0 and via_load.settings == m.settings
    np.testing.assert_array_equal(via_load.predict(test), expect)
    with pytest.raises(ConfigError, match="seed"):
        ViewMatch(seed=1, budget=SMOKE, options={"checkpoint": str(path)}).fit(test)
    bad = tmp_path / "bad.pt"
    torch.save({"format": "other"}, bad)
    with pytest.raises(ConfigError, match="not a viewmatch checkpoint"):
        ViewMatch(options={"checkpoint": str(bad)}).fit(test)


@pytest.mark.slow
def test_runner_writes_curves_card_and_ablation(synthetic_data, tmp_path):
    rec = runner.run_one(synthetic_data, "conformity", "viewmatch", 0, SMOKE, "cpu",
                         results_dir=tmp_path)
    assert rec["ablation"]["shuffled_drawing"]["auroc"]["value"] is not None
    assert "viewmatch" in rec["training"]["curves"]
    curves = list(tmp_path.glob("*.curves.json"))
    assert len(curves) == 1 and json.loads(curves[0].read_text())
    card = next(tmp_path.glob("models/*/README.md")).read_text()
    assert "Model card: viewmatch" in card and "shuffled-drawing AUROC" in card
    assert next(tmp_path.glob("models/*/model.pt")).stat().st_size > 0
    assert math.isfinite(rec["metrics"]["auroc"]["value"])


def test_coarse_to_fine_search_is_bounded_by_the_exhaustive_one(synthetic_data):
    test = get_task("conformity").pairs(synthetic_data, "test").subset(range(30))
    m = _fitted(synthetic_data)
    m.opts["azimuth_step"] = "1"
    exhaustive = m.predict(test)
    m.opts["coarse_step"] = "6"
    fast = m.predict(test)
    logits, az = m.azimuth_logits(test)
    coarse_only = 1 / (1 + np.exp(-logits[:, ::6].max(1)))
    # float32 logits: a batch of other azimuths may pick other kernels and round otherwise
    # (seen: 1.9e-9 over on one CPU); a search that missed the best azimuth is off by far more
    tol = 1e-6
    assert (fast <= exhaustive + tol).all() and (fast >= coarse_only - tol).all()
    assert np.mean(np.isclose(fast, exhaustive)) > 0.5  # the best azimuth is mostly found


def test_validation_curve_searches_coarse_to_fine_over_every_azimuth(synthetic_data):
    # the val drawings lie on all 360 degrees: a grid of every k-th azimuth alone misses
    # their own view (2.3.0: 0.799 on the grid, 0.936 exhaustive), so the curve refines
    m = _fitted(synthetic_data)
    val = m._val_pairs(get_task("conformity").pairs(synthetic_data, "train"))
    k = SMOKE_SETTINGS.val_azimuth_step
    y = val.labels.astype(np.float64)
    refined, grid = m._score(val, 1, coarse=k), m._score(val, k)
    assert (refined >= grid - 1e-6).all() and (refined > grid + 1e-6).any()
    from sklearn.metrics import roc_auc_score

    assert m.training_report()["curves"]["viewmatch"]["val_auroc"][-1] == pytest.approx(
        roc_auc_score(y, refined), abs=1e-12)
    assert roc_auc_score(y, refined) != pytest.approx(roc_auc_score(y, grid), abs=1e-9)


def test_train_pool_setting_decides_the_cap():
    cpu = get_budget("cpu")
    assert ViewMatch(budget=SMOKE).train_pairs_cap() == SMOKE.max_train_pairs
    # at cpu it draws its epochs from every training pair (chosen on validation)
    assert SETTINGS["cpu"].train_pool == "all" and ViewMatch(budget=cpu).train_pairs_cap() is None
    # the option brings back the budget's cap (how the reward models before it trained)
    old = ViewMatch(budget=cpu, options={"train_pool": "budget", "pairs_per_epoch": "8000"})
    assert old.train_pairs_cap() == cpu.max_train_pairs and old.pairs_per_epoch == 8000
    assert old.config()["settings"]["train_pool"] == "budget"
    with pytest.raises(ConfigError, match="train_pool"):
        ViewMatch(budget=cpu, options={"train_pool": "some"})
