"""``linedraw``: the surfel splat, the crop the scoring takes, training on redrawn states,
scores, checkpoints, and the line measure it shares with ``redraw2d``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.linedraw import SETTINGS, LineDraw
from baselines.linedraw.baseline import MARGIN_PX, _cover_box, balanced_states
from baselines.linedraw.net import LineNet
from baselines.linedraw.splat import CHANNELS, nearest_per_pixel, splat
from benchmark.budget import get_budget
from benchmark.data import BenchmarkData
from benchmark.registry import get_task
from builder import camera
from builder.errors import ConfigError, DatasetError

SMOKE = get_budget("smoke")


def _square(n=4000, facing=True, seed=0):
    """Points of a flat square through the origin, facing the azimuth-0 camera (or away)."""
    cam = camera.Camera(0.0)
    f = cam.eye / np.linalg.norm(cam.eye)  # towards the eye
    right, down = cam.rotation[0], cam.rotation[1]
    uv = np.random.default_rng(seed).uniform(-0.15, 0.15, (n, 2))
    pts = uv[:, :1] * right + uv[:, 1:] * down
    nrm = np.tile(f if facing else -f, (n, 1))
    return pts.astype(np.float32), nrm.astype(np.float32)


# ---------------------------------------------------------------------- splat
def test_splat_of_a_facing_square_is_one_smooth_face():
    pts, nrm = _square()
    img = splat(pts, nrm, 0.0, radius=3)
    assert img.shape == (CHANNELS, 256, 256) and img.dtype == np.float32
    cover = img[0] > 0
    # the square fills a solid block: no holes inside its box
    v, u = np.nonzero(cover)
    inner = cover[v.min() + 4:v.max() - 3, u.min() + 4:u.max() - 3]
    assert inner.all()
    # one normal, towards the camera (camera frame z is forward)
    np.testing.assert_allclose(img[2:5][:, cover].T, [[0.0, 0.0, -1.0]] * cover.sum(), atol=1e-5)
    # tangent-plane depth: a face seen head-on has one depth, not one per disk
    depth = img[1][cover]
    assert depth.max() - depth.min() < 1e-3
    assert (img[5][cover] >= 0).all() and (img[5][cover] <= 1).all()


def test_splat_drops_back_faces_and_ignores_point_order():
    pts, nrm = _square()
    assert not splat(pts, -nrm, 0.0).any()  # normals away from the eye: hidden
    perm = np.random.default_rng(1).permutation(len(pts))
    np.testing.assert_array_equal(splat(pts, nrm, 0.0), splat(pts[perm], nrm[perm], 0.0))


def test_the_nearer_face_wins():
    pts, nrm = _square()
    toward = (camera.Camera(0.0).eye / camera.DISTANCE).astype(np.float32)
    both = np.concatenate([pts, pts + 0.1 * toward]), np.concatenate([nrm, nrm])
    img = splat(*both, 0.0)
    near = splat(pts + 0.1 * toward, nrm, 0.0)
    cover = near[0] > 0
    np.testing.assert_allclose(img[1][cover], near[1][cover], atol=1e-6)


@pytest.mark.parametrize("n_pixels", [64 * 64, 1 << 17])
def test_nearest_per_pixel_is_the_lexsort_winner(n_pixels):
    rng = np.random.default_rng(3)
    k = 5000
    pix = rng.integers(0, min(n_pixels, 900), k)  # ~5 entries a pixel
    z = rng.integers(0, 4, k) / 4.0  # coarse: many exact depth ties
    rad = rng.integers(0, 3, k) / 3.0  # ties in the radius too, then by position
    x, y = rng.integers(0, 3, k) / 3.0, rng.random(k)
    order = np.lexsort((y, x, rad, z, pix))
    first = np.r_[True, pix[order][1:] != pix[order][:-1]]
    np.testing.assert_array_equal(nearest_per_pixel(pix, z, rad, x, y, n_pixels), order[first])
    assert nearest_per_pixel(pix[:0], z[:0], rad[:0], x[:0], y[:0], n_pixels).shape == (0,)


def test_cover_box_keeps_the_margin_and_the_grid():
    cover = np.zeros((256, 256), bool)
    cover[100:121, 60:67] = True
    box = v0, v1, u0, u1 = _cover_box(cover, 256)
    assert all(b % 4 == 0 for b in box)
    assert v0 <= 100 - MARGIN_PX and v1 >= 121 + MARGIN_PX
    assert u0 <= 60 - MARGIN_PX and u1 >= 67 + MARGIN_PX
    edge = np.zeros((256, 256), bool)
    edge[0:3, 250:256] = True
    assert _cover_box(edge, 256) == (0, 44, 208, 256)


def test_a_crop_with_the_margin_gives_the_full_image_logits():
    """Scoring runs the network on the covered box with its margin only: the margin
    must exceed the receptive field, or the lines over the cloud would differ from the
    full image's."""
    torch.manual_seed(0)
    net = LineNet(16).eval()
    pts, nrm = _square(2000)
    x = splat(pts, nrm, 0.0)
    v0, v1, u0, u1 = _cover_box(x[0] > 0, 256)
    vv, uu = np.nonzero(x[0] > 0)
    with torch.no_grad():
        full = net(torch.from_numpy(x[None]))[0, 0].numpy()
        crop = net(torch.from_numpy(np.ascontiguousarray(x[None, :, v0:v1, u0:u1])))[0, 0].numpy()
    inner = (slice(vv.min(), vv.max() + 1), slice(uu.min(), uu.max() + 1))
    got = crop[inner[0].start - v0:inner[0].stop - v0, inner[1].start - u0:inner[1].stop - u0]
    np.testing.assert_allclose(got, full[inner], atol=1e-5)


def test_scoring_runs_the_folded_net_with_the_nets_logits():
    """Scoring folds batch norm into the convolutions: the same logits as the net in
    eval mode, and a new net (a load, a fit) gets a new folded copy."""
    m = LineDraw(seed=0, budget=SMOKE)
    torch.manual_seed(0)
    m.net = LineNet(8)
    for bn in (mod for mod in m.net.modules() if isinstance(mod, torch.nn.BatchNorm2d)):
        bn.running_mean.uniform_(-0.5, 0.5)  # statistics a trained net would have
        bn.running_var.uniform_(0.5, 2.0)
    pts, nrm = _square(2000)
    x = splat(pts, nrm, 0.0)[None, :, 64:192, 64:192]
    np.testing.assert_allclose(m._logits(x, scoring=True), m._logits(x), atol=1e-5)
    assert m._scoring_net() is m._scoring_net()
    first = m._scoring_net()
    m.net = LineNet(8)
    assert m._scoring_net() is not first
    np.testing.assert_allclose(m._logits(x, scoring=True), m._logits(x), atol=1e-5)


# ------------------------------------------------------------------- the model
def test_balanced_states_take_each_furniture_alike():
    import pandas as pd

    t = pd.DataFrame({"state_id": [f"s{i:02d}" for i in range(9)],
                      "furniture_id": ["a"] * 6 + ["b"] * 3})
    got = balanced_states(t, 2, np.random.default_rng(0))
    assert len(got) == 4 and sum(g in {"s06", "s07", "s08"} for g in got) == 2
    assert got == balanced_states(t, 2, np.random.default_rng(0))
    assert len(balanced_states(t, 5, np.random.default_rng(0))) == 8  # b has 3


@pytest.fixture(scope="module")
def fitted(smoke_dataset):
    data = BenchmarkData(smoke_dataset)
    m = LineDraw(seed=0, budget=SMOKE)
    m.fit(get_task("conformity").pairs(data, "train"))
    return data, m


@pytest.mark.slow
def test_fit_reports_curves_and_predicts_scores(fitted, tmp_path):
    data, m = fitted
    rep = m.training_report()
    c = rep["curves"]["linedraw"]
    assert c["epoch"] == [1] and np.isfinite(c["train_loss"]).all()
    assert 0 <= c["val_precision"][0] <= 1 and 0 <= c["val_recall"][0] <= 1
    assert m.trained_on["n_states"] > 0 and m.trained_on["split"] == "train"
    test = get_task("conformity").pairs(data, "test")
    sub = test.subset(np.arange(min(6, len(test))))
    s = m.predict(sub)
    assert s.shape == (len(sub),) and ((s >= 0) & (s <= 1)).all()
    # a checkpoint gives the same scores back
    path = m.save_checkpoint(tmp_path / "model.pt")
    again = LineDraw(seed=0, budget=SMOKE, options={"checkpoint": str(path)})
    again.fit(sub)
    np.testing.assert_array_equal(again.predict(sub), s)
    loaded = LineDraw(seed=3, budget=SMOKE)
    loaded.load(path)
    assert loaded.seed == 0 and loaded.settings == m.settings
    blob = torch.load(path, weights_only=False)
    blob["settings"]["azimuth_step"] = 10  # a setting of another version
    torch.save(blob, tmp_path / "other.pt")
    with pytest.raises(ConfigError, match="settings this code does not know .azimuth_step"):
        LineDraw(budget=SMOKE).load(tmp_path / "other.pt")
    written = m.save_artifacts(tmp_path / "out", "conformity__linedraw__seed0",
                               {"task": "conformity"})
    card = written[-1].read_text()
    assert written[0].name == "model.pt" and "| 1 |" in card and "val precision" in card


@pytest.mark.slow
def test_lines_are_the_score_of_a_pair(fitted):
    """The score is the logistic of recall_weight * recall - distance of the predicted
    lines at the best azimuth: recomputed here from lines() for one pair."""
    from builder import difficulty

    data, m = fitted
    pairs = get_task("conformity").pairs(data, "test").subset([0])
    row = pairs.frame.iloc[0]
    pts, nrm = data.clouds([row["state_id"]], normals=True)
    goal = difficulty.Drawing.of(data.image(row["view_id"]))
    best = max(
        m.settings.recall_weight * r - d for d, r in (
            difficulty.distance_and_recall(m.lines(pts[0], nrm[0], float(a)), goal)
            for a in m.scoring_azimuths(data, "test")))
    assert m.predict(pairs)[0] == pytest.approx(1.0 / (1.0 + np.exp(-best)))


def test_training_needs_usd_layers(synthetic_data):
    m = LineDraw(seed=0, budget=SMOKE)
    with pytest.raises(DatasetError, match="USD layer"):
        m.fit(get_task("conformity").pairs(synthetic_data, "train"))


def test_bad_options_are_refused():
    with pytest.raises(ConfigError, match="states_per_furniture"):
        LineDraw(budget=SMOKE, options={"states_per_furniture": "0"})
    with pytest.raises(ConfigError, match="recall_weight"):
        LineDraw(budget=SMOKE, options={"recall_weight": "-1"})
    with pytest.raises(RuntimeError, match="before fit"):
        LineDraw(budget=SMOKE).predict(None)
    assert LineDraw(budget=SMOKE, options={"recall_weight": "2"}).settings.recall_weight == 2.0
    assert SETTINGS["cpu"].recall_weight == 4.0 and SETTINGS["cpu"].threshold == 0.0


def test_scoring_azimuths_are_multiples_of_the_step():
    class Data:
        def __init__(self, a):
            self.a = np.asarray(a)

        def azimuths(self, split):
            return self.a

    m = LineDraw(budget=SMOKE, options={"azimuth_deg": "10"})
    assert m.scoring_azimuths(Data(range(90)), "test").tolist() == list(range(0, 90, 10))
    assert m.scoring_azimuths(Data(range(0, 90, 10)), "test").tolist() == list(range(0, 90, 10))
    assert m.scoring_azimuths(Data([45]), "test").tolist() == [45]  # learned2d view="goal"


def test_soft_match_is_the_line_measure_for_sure_lines():
    """match='soft' weighs the measures by the line probabilities: with logits far from 0
    it gives the measures of the thresholded lines; with doubt it lies between."""
    from builder import difficulty

    goal_lines = np.zeros((64, 64), bool)
    goal_lines[20, 10:50] = True
    goal = difficulty.Drawing(goal_lines, goal_lines)
    drawn = np.zeros((64, 64), bool)
    drawn[21, 10:30] = True
    drawn[40, 10:20] = True
    hard = LineDraw(budget=SMOKE)
    soft = LineDraw(budget=SMOKE, options={"match": "soft"})
    sure = np.where(drawn, 40.0, -40.0).astype(np.float32)
    np.testing.assert_allclose(soft.measures(sure, goal), hard.measures(sure, goal), atol=1e-6)
    assert hard.measures(sure, goal) == difficulty.distance_and_recall(drawn, goal)
    # the stray line made doubtful: it weighs less in the distance
    doubt = sure.copy()
    doubt[40, 10:20] = 0.0
    assert soft.measures(doubt, goal)[0] < hard.measures(sure, goal)[0]
    with pytest.raises(ConfigError, match="match"):
        LineDraw(budget=SMOKE, options={"match": "fuzzy"})
