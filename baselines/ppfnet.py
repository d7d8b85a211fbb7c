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
    offset = (torch.arange(b, device=x.device) * n).view(b, *([1] * (idx.dim() - 1)))
    flat = (idx + offset).reshape(-1)
    return x.reshape(b * n, c).index_select(0, flat).view(*idx.shape, c)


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


class PPFConv(nn.Module):
    """``x'_i = max_{j in N(i)} h([x_j, ppf(i, j)])`` with ``h`` a 2-layer MLP.

    The first linear layer of ``h`` is split into a per-point part (on ``x``, computed
    once per point, then gathered) and a per-pair part (on ``ppf``): the same function
    as the linear layer on the concatenation, ``k`` times cheaper.
    """

    def __init__(self, in_channels: int, hidden: int, out_channels: int):
        super().__init__()
        self.lin_x = nn.Linear(in_channels, hidden, bias=False) if in_channels else None
        self.lin_ppf = nn.Linear(4, hidden)
        self.lin_out = nn.Linear(hidden, out_channels)

    def forward(self, x: torch.Tensor | None, ppf: torch.Tensor, idx: torch.Tensor):
        """``x`` (b, n, c) or None, ``ppf`` (b, n, k, 4), ``idx`` (b, n, k) -> (b, n, out)."""
        h = self.lin_ppf(ppf)
        if self.lin_x is not None:
            h = h + gather_points(self.lin_x(x), idx)
        # max() with indices: its backward is a scatter, far cheaper than amax()'s
        return self.lin_out(torch.relu(h)).max(dim=2).values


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
        return torch.relu(self.pointnet[:-1](x).max(dim=1).values)
