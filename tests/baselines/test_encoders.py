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


# ------------------------------------------------------- PPFNet against its definition
#: PPFNet's state dict as checkpoints of the straightforward module hold it (k 16).
PPFNET_STATE = {
    "conv1.lin_ppf.weight": (32, 4), "conv1.lin_ppf.bias": (32,),
    "conv1.lin_out.weight": (32, 32), "conv1.lin_out.bias": (32,),
    "conv2.lin_x.weight": (32, 32),
    "conv2.lin_ppf.weight": (32, 4), "conv2.lin_ppf.bias": (32,),
    "conv2.lin_out.weight": (32, 32), "conv2.lin_out.bias": (32,),
    "pointnet.0.weight": (128, 32), "pointnet.0.bias": (128,),
    "pointnet.2.weight": (512, 128), "pointnet.2.bias": (512,),
}


def _reference_ppfnet(state, ppf, idx):
    """PPFNet as defined, from a state dict: each PPF layer one linear layer on the
    concatenation ``[x_j, ppf(i, j)]`` of every pair, ReLU, linear (bias included),
    max over the pairs; ReLU; PointNet layers, ReLU, max over the points."""
    f = torch.nn.functional
    b = torch.arange(idx.shape[0]).view(-1, 1, 1)

    def conv(name, x):
        w = state[f"{name}.lin_ppf.weight"]
        feats = ppf
        if x is not None:  # the neighbour's feature, gathered for every pair
            feats = torch.cat([x[b, idx], ppf], dim=-1)
            w = torch.cat([state[f"{name}.lin_x.weight"], w], dim=1)
        h = torch.relu(f.linear(feats, w, state[f"{name}.lin_ppf.bias"]))
        y = f.linear(h, state[f"{name}.lin_out.weight"], state[f"{name}.lin_out.bias"])
        return y.max(dim=2).values

    x = torch.relu(conv("conv1", None))
    x = torch.relu(conv("conv2", x))
    z = torch.relu(f.linear(x, state["pointnet.0.weight"], state["pointnet.0.bias"]))
    z = torch.relu(f.linear(z, state["pointnet.2.weight"], state["pointnet.2.bias"]))
    return z.max(dim=1).values


def _random_state(seed):
    g = torch.Generator().manual_seed(seed)
    return {k: (torch.randn(s, generator=g) / (s[-1] ** 0.5 if len(s) == 2 else 4))
            for k, s in PPFNET_STATE.items()}


@pytest.mark.parametrize("k,duplicates", [(16, False), (12, False), (8, True)])
def test_ppfnet_equals_its_straightforward_formulation(k, duplicates):
    """The reformulated PPFNet (per-point part gathered, biases after the max, fused
    pair MLP, sparse backward of the pooled layer) loads a checkpoint of the old module
    (same keys and shapes) and computes the same features and the same gradients, as
    the straightforward formulation does from that checkpoint."""
    p, q = _cloud(96, seed=k)
    if duplicates:  # exact ties in the max over pairs and over points
        dup = torch.arange(0, 90, 7)
        p[:, dup + 1], q[:, dup + 1] = p[:, dup], q[:, dup]
    state = _random_state(k)
    net = PPFNet(k=k)
    assert {n: tuple(v.shape) for n, v in net.state_dict().items()} == PPFNET_STATE
    net.load_state_dict(state, strict=True)
    ref_state = {n: v.clone().requires_grad_(True) for n, v in state.items()}
    g = net.geometry(p, q)
    want = _reference_ppfnet(ref_state, g["ppf"], g["idx"])
    got = net(p, q, g)
    assert got.shape == want.shape == (2, 512)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    # a loss that weighs every output differently: a wrong gradient cannot cancel out
    wts = torch.randn(2, 512, generator=torch.Generator().manual_seed(1))
    (want * wts).sum().backward()
    (got * wts).sum().backward()
    for name, param in net.named_parameters():
        ref = ref_state[name].grad
        assert ref.abs().sum() > 0, name  # the case exercises every parameter
        torch.testing.assert_close(param.grad, ref, rtol=1e-4, atol=1e-5, msg=name)
    with torch.no_grad():  # inference (amax, no autograd functions): the same values
        assert torch.equal(net(p, q, g), got.detach())


def test_ppfnet_gradient_reaches_the_inputs_features_like_autograd():
    """The fused pair function's gradients with respect to its per-pair inputs too."""
    enc = PPFNet(k=8)
    p, q = _cloud(48)
    g = enc.geometry(p, q)
    ppf = g["ppf"].clone().requires_grad_(True)
    x = torch.randn(2, 48, 32, requires_grad=True)
    ref_state = {n: v.detach() for n, v in enc.state_dict().items()}
    f = torch.nn.functional
    b = torch.arange(2).view(-1, 1, 1)
    h = torch.relu(f.linear(torch.cat([x[b, g["idx"]], ppf], -1),
                            torch.cat([ref_state["conv2.lin_x.weight"],
                                       ref_state["conv2.lin_ppf.weight"]], 1),
                            ref_state["conv2.lin_ppf.bias"]))
    want = f.linear(h, ref_state["conv2.lin_out.weight"],
                    ref_state["conv2.lin_out.bias"]).max(dim=2).values
    got = enc.conv2(x, ppf, g["idx"])
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    wts = torch.randn(want.shape, generator=torch.Generator().manual_seed(2))
    gx_want, gp_want = torch.autograd.grad((want * wts).sum(), [x, ppf])
    gx, gp = torch.autograd.grad((got * wts).sum(), [x, ppf])
    torch.testing.assert_close(gx, gx_want, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(gp, gp_want, rtol=1e-4, atol=1e-5)
