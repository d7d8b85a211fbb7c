import numpy as np
import pytest
import torch

from baselines.pointnet2 import PointNet2, ball_query, farthest_point_sample
from baselines.ppfnet import PPFNet, knn_indices, point_pair_features


def _cloud(n=200, seed=0):
    g = torch.Generator().manual_seed(seed)
    p = torch.rand(2, n, 3, generator=g) - 0.5
    q = torch.nn.functional.normalize(torch.randn(2, n, 3, generator=g), dim=-1)
    return p * 0.5, q


def _rotation(seed=1):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return torch.tensor(q * np.sign(np.linalg.det(q)), dtype=torch.float32)


def test_knn_matches_brute_force():
    p, _ = _cloud(100)
    idx = knn_indices(p, 8)
    assert idx.shape == (2, 100, 8)
    assert (idx[..., 0] == torch.arange(100)).all()  # the point itself first
    d = ((p[:, :, None] - p[:, None]) ** 2).sum(-1).numpy()
    for b in range(2):
        want = np.argsort(d[b], axis=1, kind="stable")[:, :8]
        got = idx[b].numpy()
        assert np.allclose(np.take_along_axis(d[b], got, 1), np.take_along_axis(d[b], want, 1),
                           atol=1e-6)


def test_point_pair_features_known_values():
    pi, pj = torch.tensor([[0.0, 0, 0]]), torch.tensor([[2.0, 0, 0]])
    ni, nj = torch.tensor([[0.0, 0, 1]]), torch.tensor([[1.0, 0, 0]])
    f = point_pair_features(pi, pj, ni, nj)[0]
    assert torch.allclose(f, torch.tensor([2.0, np.pi / 2, 0.0, np.pi / 2]), atol=1e-6)
    assert torch.equal(point_pair_features(pi, pi, ni, ni)[0], torch.zeros(4))


def test_ppfnet_is_invariant_to_rigid_motions_and_order():
    p, q = _cloud(300)
    net = PPFNet(k=12).eval()
    with torch.no_grad():
        f = net(p, q)
        r = _rotation()
        moved = net(p @ r.T + torch.tensor([0.1, -0.2, 0.05]), q @ r.T)
        perm = torch.randperm(300, generator=torch.Generator().manual_seed(3))
        shuffled = net(p[:, perm], q[:, perm])
    assert f.shape == (2, 512)
    assert torch.allclose(f, moved, atol=1e-4, rtol=1e-4)
    assert torch.allclose(f, shuffled, atol=1e-5)
    assert not torch.allclose(f[0], f[1])  # different clouds, different features


def test_farthest_point_sample_matches_reference():
    p, _ = _cloud(150)
    idx = farthest_point_sample(p, 20)
    for b in range(2):
        x = p[b].numpy().astype(np.float64)
        want, dist = [0], np.full(150, np.inf)
        for _ in range(19):
            dist = np.minimum(dist, ((x - x[want[-1]]) ** 2).sum(1))
            want.append(int(dist.argmax()))
        assert idx[b].tolist() == want


def test_ball_query_first_points_within_radius():
    p, _ = _cloud(150)
    centre = p[:, [0, 5, 9]]
    idx = ball_query(p, centre, 0.15, 16)
    d = torch.cdist(centre, p)
    for b in range(2):
        for s in range(3):
            inside = torch.nonzero(d[b, s] <= 0.15).flatten().tolist()
            want = (inside + [inside[0]] * 16)[:16]
            assert idx[b, s].tolist() == want


@pytest.mark.parametrize("ratios,k", [((0.5, 0.25), 16), ((0.25, 0.25), 8)])
def test_pointnet2_shapes_and_training_mode(ratios, k):
    p, q = _cloud(128)
    net = PointNet2(ratios=ratios, k=k)
    out = net(p, q)
    assert out.shape == (2, 512)
    out.sum().backward()
    assert all(x.grad is not None for x in net.parameters())


@pytest.mark.parametrize("enc", [PPFNet(k=8), PointNet2(ratios=(0.25, 0.25), k=16)])
def test_cached_geometry_gives_the_same_features(enc):
    """Per-state inputs computed once (as the training caches them) change nothing."""
    p, q = _cloud(128)
    g = enc.geometry(p, q)
    assert all(not v.requires_grad for v in g.values())
    compact = {k: v if v.is_floating_point() else v.to(torch.int16).long() for k, v in g.items()}
    enc.eval()
    with torch.no_grad():
        assert torch.equal(enc(p, q), enc(p, q, compact))
    # and per state: a cloud's geometry does not depend on the others of its batch
    one = enc.geometry(p[1:], q[1:])
    assert all(torch.equal(one[k][0], g[k][1]) for k in g)


def test_ppfnet_pools_before_its_last_relu_with_the_same_result():
    enc = PPFNet(k=8)
    p, q = _cloud(64)
    g = enc.geometry(p, q)
    x = torch.relu(enc.conv2(torch.relu(enc.conv1(None, g["ppf"], g["idx"])), g["ppf"], g["idx"]))
    with torch.no_grad():
        assert torch.equal(enc(p, q), enc.pointnet(x).max(dim=1).values)
