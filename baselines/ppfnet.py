"""PPFNet point encoder in plain torch (the AssembleRL-2D thesis' point branch).

Deng et al., *PPFNet: Global Context Aware Local Features for Robust 3D Point
Matching* (CVPR 2018), as PyTorch Geometric's ``PPFConv`` implements it: each point's
feature is the max over its local neighbourhood (the k nearest points, itself
included) of an MLP of the **point pair feature**

    ppf(i, j) = (|d|, angle(n_i, d), angle(n_j, d), angle(n_i, n_j)),  d = p_j - p_i

concatenated with the neighbour's previous feature. Two such layers, then shared
PointNet layers and a max pool over points give one 512-d vector per cloud. Plain
torch (``torch.cdist`` + ``topk`` for the kNN graph, advanced indexing to gather):
PyG's ``knn_graph`` needs the compiled ``torch-cluster`` extension.

The layers compute that function, with the parameters of the straightforward modules
(checkpoints load unchanged), in fewer passes over the (b, n, k, .) pair tensors: see
:class:`PPFConv` and :func:`max_over_points_of_linear`; ``tests/baselines/test_encoders.py``
checks outputs and gradients against the straightforward formulation.
"""

from __future__ import annotations

import torch
from torch import nn

#: Clouds are in their complete furniture's normalized frame (longest side 0.5 m,
#: centred): a fixed scale (not per cloud: size tells incomplete states apart) maps
#: them into [-1, 1], the range point-network defaults are made for.
POS_SCALE = 4.0
#: kNN distance matrices are computed for this many point pairs at a time at most.
_KNN_BLOCK = 1 << 24


def gather_points(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Rows of per-cloud features at per-cloud indices.

    Parameters
    ----------
    x : (b, n, c) float
    idx : (b, ...) int64
        Indices into the ``n`` axis.

    Returns
    -------
    out : (b, ..., c) float
    """
    b, n, c = x.shape
    # index_select on the flattened points: ~2x faster than advanced indexing on CPU
    flat = flat_point_indices(idx, n)
    return x.reshape(b * n, c).index_select(0, flat).view(*idx.shape, c)


def flat_point_indices(idx: torch.Tensor, n: int) -> torch.Tensor:
    """``(b * ...,) int64``: per-cloud indices ``idx`` (b, ...) into the ``n`` points of
    each cloud, as row indices of the clouds' points stacked as one (b * n, c) matrix."""
    b = idx.shape[0]
    offset = (torch.arange(b, device=idx.device) * n).view(b, *([1] * (idx.dim() - 1)))
    return (idx + offset).reshape(-1)


@torch.no_grad()
def knn_indices(points: torch.Tensor, k: int) -> torch.Tensor:
    """The ``k`` nearest points of every point, the point itself first.

    Parameters
    ----------
    points : (b, n, 3) float

    Returns
    -------
    idx : (b, n, k) int64
        ``idx[..., 0]`` is the point itself (its distance is set below any other, so
        duplicate points cannot displace it); the rest by increasing distance.
    """
    b, n, _ = points.shape
    k = min(k, n)
    step = max(1, _KNN_BLOCK // max(1, n * n))
    out = []
    eye = torch.eye(n, dtype=torch.bool, device=points.device)
    for s in range(0, b, step):
        d = torch.cdist(points[s : s + step], points[s : s + step])
        d.masked_fill_(eye, -1.0)
        out.append(d.topk(k, dim=-1, largest=False, sorted=True).indices)
    return torch.cat(out)


def _angle(v1: torch.Tensor, v2: torch.Tensor) -> torch.Tensor:
    """Angle between vectors along the last axis, in [0, pi] (0 for a zero vector)."""
    return torch.atan2(torch.linalg.cross(v1, v2, dim=-1).norm(dim=-1), (v1 * v2).sum(-1))


def point_pair_features(
    pos_i: torch.Tensor, pos_j: torch.Tensor, normal_i: torch.Tensor, normal_j: torch.Tensor
) -> torch.Tensor:
    """The 4-d point pair feature of point pairs (broadcasting).

    Parameters
    ----------
    pos_i, pos_j, normal_i, normal_j : (..., 3) float

    Returns
    -------
    ppf : (..., 4) float
        ``|d|``, ``angle(n_i, d)``, ``angle(n_j, d)``, ``angle(n_i, n_j)`` with
        ``d = pos_j - pos_i`` (angles in radians).
    """
    d = pos_j - pos_i
    d, normal_i, normal_j = torch.broadcast_tensors(d, normal_i, normal_j)
    return torch.stack(
        [d.norm(dim=-1), _angle(normal_i, d), _angle(normal_j, d), _angle(normal_i, normal_j)],
        dim=-1,
    )


def max_along_1(y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``y.max(dim=1)`` of a contiguous (a, m, c) tensor: values and indices (a, c).

    As a channels-last ``max_pool2d`` with a (m, 1) window: its CPU kernel compares
    whole channel rows at once (vectorized), ~8x faster than ``max``'s per-element loop
    over a middle axis. The same values and the same index, the first maximal one (a
    NaN's index where there is a NaN, the last NaN where ``max`` gives the first).
    """
    a, m, c = y.shape
    x = y.view(a, m, 1, c).permute(0, 3, 1, 2)  # (a, c, m, 1) in channels-last strides
    vals, idx = torch.nn.functional.max_pool2d(x, (m, 1), return_indices=True)
    return vals.view(a, c), idx.view(a, c)


def _grad_wanted(*tensors: torch.Tensor) -> bool:
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


def max_over_points_of_linear(z: torch.Tensor, lin: nn.Linear) -> torch.Tensor:
    """``lin(z).max(dim=1).values`` for ``z`` (b, n, d): the same values and gradients.

    * The bias is added after the max: ``max_j (y_j + b) = max_j y_j + b`` per channel,
      exactly so in floats too (rounding ``y + b`` is monotone in ``y``).
    * The max's gradient reaches one point per cloud and output channel, so the linear's
      backward needs only those rows: the argmax is taken without autograd, the pooled
      rows are gathered (b, out, d) and their outputs recomputed as dot products, whose
      gradients are the dense backward's restricted to its non-zero terms (``1/n`` of
      the work: 512 rows of 256 x 512 for the point network's last layer). The values
      are the full product's max, bit for bit (the recomputed part enters as
      ``sel - sel.detach()``, an exact zero that carries the gradient).
    * Without gradients: ``amax``, the same values.
    """
    w = lin.weight
    if not _grad_wanted(z, w):
        out = (z @ w.T).amax(dim=1)
    else:
        with torch.no_grad():
            vals, idx = max_along_1(z @ w.T)  # (b, out): first maximal point, as max()
        sel = torch.einsum("bcd,cd->bc", gather_points(z, idx), w)
        out = vals + (sel - sel.detach())
    return out + lin.bias if lin.bias is not None else out


def _pair_preactivation(p, wp, bp, per_point, rows):
    """``h = per_point[rows] + p W_p^T`` (``bp + p W_p^T`` without per-point features)."""
    if per_point is None:
        return torch.addmm(bp, p, wp.T)
    h = per_point.index_select(0, rows)
    return h.addmm_(p, wp.T)


class _PairMLPMax(torch.autograd.Function):
    """``max_j relu(h_ij) W_o^T`` over each point's ``k`` pairs, ``h`` as
    :func:`_pair_preactivation`; its backward is autograd's for these ops (the max's
    scatter into zeros, the linear's and ReLU's backward, ``index_select``'s
    ``index_add_``), computed with three (m k, hidden) buffers where autograd makes six
    to eight: the pre-activation is rectified in place, the max's scatter reuses the
    product's storage, the ReLU's backward writes into the gradient it masks.
    """

    @staticmethod
    def forward(ctx, p, wp, bp, per_point, rows, wo, k):
        r = _pair_preactivation(p, wp, bp, per_point, rows).clamp_min_(0)
        y = r @ wo.T
        vals, arg = max_along_1(y.view(-1, k, y.shape[1]))  # first maximal pair
        ctx.save_for_backward(p, wp, wo, r, arg, rows)
        ctx.buffer, ctx.k = y, k  # storage only: overwritten by every backward
        ctx.pp_shape = None if per_point is None else per_point.shape
        return vals

    @staticmethod
    def backward(ctx, g):
        p, wp, wo, r, arg, rows = ctx.saved_tensors
        need = ctx.needs_input_grad
        c = wo.shape[0]
        grad = ctx.buffer.view(-1, ctx.k, c).zero_()
        grad = grad.scatter_(1, arg.unsqueeze(1), g.unsqueeze(1)).view(-1, c)
        g_wo = grad.T @ r if need[5] else None
        grad_h = grad @ wo
        torch.ops.aten.threshold_backward.grad_input(grad_h, r, 0, grad_input=grad_h)
        g_p = grad_h @ wp if need[0] else None
        g_wp = (p.T @ grad_h).T if need[1] else None  # ~2x faster than grad_h.T @ p
        g_bp = grad_h.sum(0) if need[2] else None
        g_pp = (grad_h.new_zeros(ctx.pp_shape).index_add_(0, rows, grad_h)
                if need[3] else None)
        return g_p, g_wp, g_bp, g_pp, None, g_wo, None


class PPFConv(nn.Module):
    """``x'_i = max_{j in N(i)} h([x_j, ppf(i, j)])`` with ``h`` a 2-layer MLP.

    Computed as the same function, in fewer passes over the (b, n, k, hidden) pair
    tensors: the first linear layer of ``h`` is split into a per-point part (on ``x``,
    with the layer's bias: computed once per point, then gathered) and a per-pair part
    (on ``ppf``, accumulated in place into the gathered rows); the second layer's bias
    is added after the max (exact: see :func:`max_over_points_of_linear`); with
    gradients, the pair MLP and its max are one autograd function
    (:class:`_PairMLPMax`) that needs fewer pair buffers, without them the max is
    ``amax``. The straightforward formulation (one linear layer on the concatenation
    ``[x_j, ppf]``, ReLU, linear, max) is the reference of
    ``tests/baselines/test_encoders.py``, for the outputs and the gradients.
    """

    def __init__(self, in_channels: int, hidden: int, out_channels: int):
        super().__init__()
        self.lin_x = nn.Linear(in_channels, hidden, bias=False) if in_channels else None
        self.lin_ppf = nn.Linear(4, hidden)
        self.lin_out = nn.Linear(hidden, out_channels)

    def forward(self, x: torch.Tensor | None, ppf: torch.Tensor, idx: torch.Tensor):
        """``x`` (b, n, c) or None, ``ppf`` (b, n, k, 4), ``idx`` (b, n, k) -> (b, n, out)."""
        b, n, k, _ = ppf.shape
        p = ppf.reshape(b * n * k, 4)
        wp, bp = self.lin_ppf.weight, self.lin_ppf.bias
        per_point = rows = None
        if self.lin_x is not None:  # (x W_x^T + b)_j + ppf W_p^T: per point, k times cheaper
            per_point = torch.addmm(bp, x.reshape(b * n, -1), self.lin_x.weight.T)
            rows = flat_point_indices(idx, n)
            bp = None
        wo = self.lin_out.weight
        if _grad_wanted(p, wp, wo, *(t for t in (bp, per_point) if t is not None)):
            out = _PairMLPMax.apply(p, wp, bp, per_point, rows, wo, k)
        else:
            r = _pair_preactivation(p, wp, bp, per_point, rows).clamp_min_(0)
            out = (r @ wo.T).view(-1, k, wo.shape[0]).amax(dim=1)
        if self.lin_out.bias is not None:
            out = out + self.lin_out.bias
        return out.view(b, n, -1)


class PPFNet(nn.Module):
    """Cloud -> 512-d feature: two PPF layers, shared PointNet layers, max pool.

    Parameters
    ----------
    k : int
        Neighbourhood size (the point itself included).
    channels : int
        Width of the PPF layers (32, as PyTorch Geometric's PPFNet example).
    out_dim : int
        Output feature size (512, as ResNet18's pooled features it is summed with).
    """

    kind = "ppfnet"

    def __init__(self, k: int = 16, channels: int = 32, out_dim: int = 512):
        super().__init__()
        self.k = k
        self.out_dim = out_dim
        self.conv1 = PPFConv(0, channels, channels)
        self.conv2 = PPFConv(channels, channels, channels)
        self.pointnet = nn.Sequential(
            nn.Linear(channels, 128), nn.ReLU(), nn.Linear(128, out_dim), nn.ReLU()
        )

    def config(self) -> dict:
        return {"kind": self.kind, "k": self.k, "channels": self.conv1.lin_out.out_features,
                "out_dim": self.out_dim}

    @torch.no_grad()
    def geometry(self, points: torch.Tensor, normals: torch.Tensor) -> dict[str, torch.Tensor]:
        """The inputs of the PPF layers that depend on the cloud only (not on weights).

        Computed once per state and cached by the training (:mod:`baselines.assemblerl2d.training`):
        a kNN graph and its point pair features are a third of a step otherwise.

        Parameters
        ----------
        points, normals : (b, n, 3) float

        Returns
        -------
        geometry : dict
            ``idx`` (b, n, k) int64 neighbour indices, ``ppf`` (b, n, k, 4) float.
        """
        p = points * POS_SCALE
        idx = knn_indices(p, self.k)
        ppf = point_pair_features(
            p[:, :, None], gather_points(p, idx), normals[:, :, None], gather_points(normals, idx)
        )
        return {"idx": idx, "ppf": ppf}

    def forward(self, points: torch.Tensor, normals: torch.Tensor,
                geometry: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """``points``, ``normals`` (b, n, 3) float -> (b, out_dim) float.

        ``geometry``: :meth:`geometry` of these clouds, if cached (the same result).
        """
        g = self.geometry(points, normals) if geometry is None else geometry
        idx, ppf = g["idx"], g["ppf"]
        x = torch.relu(self.conv1(None, ppf, idx))
        x = torch.relu(self.conv2(x, ppf, idx))
        # max over points, then the last ReLU: the same values as ReLU then max (ReLU is
        # monotone), without a ReLU and its backward on every point's 512 features
        z = self.pointnet[:-2](x)
        return torch.relu(max_over_points_of_linear(z, self.pointnet[-2]))
