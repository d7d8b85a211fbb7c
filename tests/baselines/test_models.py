import numpy as np
import pytest
import torch
import torchvision
from torchvision.transforms import v2

from baselines import models
from builder.errors import ConfigError


def _drawing(seed=0):
    img = np.full((256, 256), 255, np.uint8)
    rng = np.random.default_rng(seed)
    for _ in range(6):
        r, c = rng.integers(40, 200, 2)
        img[r : r + 30, c] = 0
        img[r, c : c + 30] = 0
    return img


def test_prepare_views_is_resize_and_centre_crop():
    imgs = np.stack([_drawing(0), _drawing(1)])
    want = v2.Compose([v2.Resize(256), v2.CenterCrop(224)])(torch.from_numpy(imgs)[:, None])
    assert torch.equal(models.prepare_views(imgs, 224), want)
    small = models.prepare_views(imgs, 112)
    assert small.shape == (2, 1, 112, 112) and small.dtype == torch.uint8


def test_prepare_views_takes_any_number_of_drawings(monkeypatch):
    """Resized a chunk at a time, the same views as one by one; none gives none."""
    monkeypatch.setattr(models, "VIEW_CHUNK", 3)
    imgs = np.stack([_drawing(i) for i in range(7)])
    for crop in ("frame", "content"):
        got = models.prepare_views(imgs, 64, crop)
        one = torch.cat([models.prepare_views(imgs[i : i + 1], 64, crop) for i in range(7)])
        assert got.shape == (7, 1, 64, 64) and torch.equal(got, one)
    empty = models.prepare_views(np.empty((0, 256, 256), np.uint8), 64)
    assert empty.shape == (0, 1, 64, 64) and empty.dtype == torch.uint8


def test_augment_is_torchvision_random_affine():
    views = models.prepare_views(np.stack([_drawing(2)]), 112)
    for scale, shear in [(0.5, 10.0), (0.8, -4.0), (1.0, 0.0)]:
        ref = v2.RandomAffine(0, scale=(scale, scale), shear=(shear, shear, 0, 0), fill=255)
        got = models.augment(views, torch.tensor([[scale, shear]], dtype=torch.float64))
        assert torch.equal(got, ref(views[0])[None])
    same = models.augment(views, torch.tensor([[1.0, 0.0]], dtype=torch.float64))
    assert torch.equal(same, views)


def test_batched_augment_equals_torchvision_image_by_image():
    """One grid_sample for the batch, the same pixels as RandomAffine on each view."""
    views = models.prepare_views(np.stack([_drawing(i) for i in range(8)]), 64)
    params = models.affine_params(8, torch.Generator().manual_seed(3))
    got = models.augment(views, params)
    for i, (scale, shear) in enumerate(params.tolist()):
        ref = v2.RandomAffine(0, scale=(scale, scale), shear=(shear, shear, 0, 0), fill=255)
        assert torch.equal(got[i], ref(views[i]))
    assert models.augment(views[:0], params[:0]).shape == (0, 1, 64, 64)


def test_affine_params_ranges_and_generator():
    a = models.affine_params(1000, torch.Generator().manual_seed(1))
    b = models.affine_params(1000, torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    assert (a[:, 0] >= 0.5).all() and (a[:, 0] <= 1).all()
    assert (a[:, 1].abs() <= 10).all() and a[:, 1].min() < -9 and a[:, 1].max() > 9


def test_normalize():
    x = torch.full((1, 1, 4, 4), 255, dtype=torch.uint8)
    out = models.normalize(x)
    want = (1 - torch.tensor(models.IMAGENET_MEAN)) / torch.tensor(models.IMAGENET_STD)
    assert out.shape == (1, 3, 4, 4)
    assert torch.allclose(out[0, :, 0, 0], want)


def test_resnet_weights_loaded_from_a_local_state_dict(tmp_path):
    ref = torchvision.models.resnet18(weights=None)
    with torch.no_grad():
        ref.conv1.weight.fill_(0.25)
    path = tmp_path / "resnet18.pth"
    torch.save(ref.state_dict(), path)
    net = models.resnet18(path)
    assert torch.equal(net.conv1.weight, ref.conv1.weight)
    assert isinstance(net.fc, torch.nn.Identity)
    assert net(torch.zeros(1, 3, 64, 64)).shape == (1, 512)
    with pytest.raises(ConfigError, match="no such file"):
        models.resnet18(tmp_path / "missing.pth")
    torch.save({"conv1.weight": torch.zeros(3)}, tmp_path / "bad.pth")
    with pytest.raises(ConfigError, match="not a torchvision ResNet18"):
        models.resnet18(tmp_path / "bad.pth")
    (tmp_path / "junk.pth").write_bytes(b"junk")
    with pytest.raises(ConfigError, match="not a torch state dict"):
        models.resnet18(tmp_path / "junk.pth")


def test_conformity_net_param_groups():
    net = models.ConformityNet(models.point_encoder("ppfnet", k=8))
    groups = net.param_groups(1e-4, 1e-3, 1e-4)
    assert [g["name"] for g in groups] == ["resnet18", "points", "mlp"]
    n = sum(p.numel() for g in groups for p in g["params"])
    assert n == sum(p.numel() for p in net.parameters())
    logits = net(torch.zeros(2, 3, 64, 64), torch.rand(2, 64, 3), torch.rand(2, 64, 3))
    assert logits.shape == (2,)
    assert [m.out_features for m in net.head if isinstance(m, torch.nn.Linear)] == [128, 128, 1]


def test_conformity_net_fusions_are_the_options_choices():
    """The net and the baseline's option read one list (``baselines.choices``)."""
    from baselines.choices import FUSIONS

    for fusion in FUSIONS:
        assert models.ConformityNet(models.POINT_ENCODERS["ppfnet"](k=8),
                                    fusion=fusion).fusion == fusion
    with pytest.raises(ConfigError, match="expected one of sum, compare"):
        models.ConformityNet(models.POINT_ENCODERS["ppfnet"](k=8), fusion="product")


def test_crop_to_content_fills_the_crop_with_the_lines():
    imgs = np.full((3, 256, 256), 255, np.uint8)
    imgs[0, 100:140, 90:110] = 0  # a small box off centre: 40 px tall
    imgs[1] = _drawing(3)
    out = models.crop_to_content(imgs)
    assert out.shape == imgs.shape and out.dtype == np.uint8
    assert (out[2] == 255).all()  # no ink: unchanged
    for i in (0, 1):
        v = models.prepare_views(imgs[i : i + 1], 64, "content")[0, 0].numpy()
        ys, xs = np.nonzero(v < models.INK_LEVEL)
        tall = ys.max() - ys.min() + 1
        # the longer side fills the crop but for the margin; centred
        assert 64 / (1 + models.CONTENT_MARGIN) - 3 <= max(tall, xs.max() - xs.min() + 1) <= 64
        assert abs((ys.min() + ys.max()) / 2 - 31.5) <= 2
        frame = models.prepare_views(imgs[i : i + 1], 64)[0, 0].numpy()
        assert (frame < models.INK_LEVEL).sum() < (v < models.INK_LEVEL).sum()
    with pytest.raises(ConfigError, match="drawing crop 'tight'"):
        models.prepare_views(imgs, 64, "tight")
