"""PointNet++ point encoder in plain torch (the ablation of the thesis' PPFNet).

Qi et al., *PointNet++* (NeurIPS 2017), single-scale grouping as in PyTorch
Geometric's classification example: two set-abstraction levels (farthest point
sampling of centroids, a ball query of neighbours around each, a shared MLP on
``[x_j, p_j - p_i]``, max over the ball) and a global one (MLP on every remaining
point, max pool) to a 512-d vector. Normals are the input features. FPS and the ball
query are plain torch (PyG's ``fps``/``radius`` need the compiled ``torch-cluster``
extension); both are deterministic: FPS starts at point 0 as the reference CUDA
kernel does, and the ball keeps the lowest-indexed points within the radius, padded
with the first one.
"""

from __future__ import annotations

import torch
from torch import nn

from baselines.ppfnet import POS_SCALE, gather_points


@torch.no_grad()
def farthest_point_sample(points: torch.Tensor, m: int) -> torch.Tensor:
    """Indices of ``m`` points chosen by farthest point sampling, starting at point 0.

    Parameters
    ----------
    points : (b, n, 3) float

    Returns
    -------
    idx : (b, m) int64
    """
    b, n, _ = points.shape
    m = min(m, n)
    idx = torch.zeros(b, m, dtype=torch.long, device=points.device)
    dist = torch.full((b, n), float("inf"), device=points.device, dtype=points.dtype)
    far = torch.zeros(b, dtype=torch.long, device=points.device)
    rows = torch.arange(b, device=points.device)
    for i in range(m):
        idx[:, i] = far
        c = points[rows, far][:, None, :]
        dist = torch.minimum(dist, ((points - c) ** 2).sum(-1))
        far = dist.argmax(dim=-1)
    return idx


@torch.no_grad()
def ball_query(points: torch.Tensor, centroids: torch.Tensor, radius: float, k: int):
    """The first ``k`` points (by index) within ``radius`` of each centroid.

    Parameters
    ----------
    points : (b, n, 3) float
    centroids : (b, s, 3) float
        Points of the cloud (so every ball holds at least its centroid).

    Returns
    -------
    idx : (b, s, k) int64
        Balls with fewer than ``k`` points repeat their first one.
    """
    b, n, _ = points.shape
    k = min(k, n)
    d2 = torch.cdist(centroids, points) ** 2
    order = torch.arange(n, device=points.device).expand(d2.shape)
    masked = torch.where(d2 <= radius * radius, order, torch.full_like(order, n))
    idx = masked.topk(k, dim=-1, largest=False, sorted=True).values
    return torch.where(idx == n, idx[..., :1], idx)


def _mlp(sizes: list[int]) -> nn.Sequential:
    """Linear + BatchNorm + ReLU between sizes, the last layer plain (PyG's ``MLP``)."""
    layers: list[nn.Module] = []
    for i, (a, c) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, c))
        if i < len(sizes) - 2:
            layers += [_BatchNormLast(c), nn.ReLU()]
    return nn.Sequential(*layers)


class _BatchNormLast(nn.BatchNorm1d):
    """BatchNorm over the last axis of a tensor of any rank."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        return super().forward(x.reshape(-1, shape[-1])).reshape(shape)


class SetAbstraction(nn.Module):
    """One level: FPS centroids (a ``ratio`` of the points), ball query, MLP, max."""

    def __init__(self, ratio: float, radius: float, k: int, mlp: list[int]):
        super().__init__()
        self.ratio, self.radius, self.k = ratio, radius, k
        self.mlp = _mlp(mlp)

    @torch.no_grad()
    def sample(self, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``pos`` (b, n, 3) -> FPS centroid indices (b, m) and ball indices (b, m, k), int64."""
        m = max(1, int(round(self.ratio * pos.shape[1])))
        fps = farthest_point_sample(pos, m)
        return fps, ball_query(pos, gather_points(pos, fps), self.radius, self.k)

    def forward(self, pos: torch.Tensor, x: torch.Tensor,
                fps: torch.Tensor | None = None, ball: torch.Tensor | None = None):
        """``pos`` (b, n, 3), ``x`` (b, n, c) -> ``pos`` (b, m, 3), ``x`` (b, m, out).

        ``fps``, ``ball``: :meth:`sample` of ``pos``, if cached (the same result).
        """
        if fps is None or ball is None:
            fps, ball = self.sample(pos)
        centre = gather_points(pos, fps)
        rel = gather_points(pos, ball) - centre[:, :, None]
        h = self.mlp(torch.cat([gather_points(x, ball), rel], dim=-1))
        return centre, h.max(dim=2).values


class PointNet2(nn.Module):
    """Cloud -> 512-d feature: two set abstractions and a global one.

    Parameters
    ----------
    ratios : (float, float)
        Fraction of points kept as centroids at each level (PyG's example: 0.5, 0.25).
    radii : (float, float)
        Ball radii, in the scaled frame (the cloud times :data:`POS_SCALE`).
    k : int
        Most points per ball (PyG's example: 64).
    out_dim : int
    """

    kind = "pointnet2"

    def __init__(
        self,
        ratios: tuple[float, float] = (0.5, 0.25),
        radii: tuple[float, float] = (0.2, 0.4),
        k: int = 64,
        out_dim: int = 512,
    ):
        super().__init__()
        self.ratios, self.radii, self.k, self.out_dim = tuple(ratios), tuple(radii), k, out_dim
        self.sa1 = SetAbstraction(ratios[0], radii[0], k, [3 + 3, 64, 64, 128])
        self.sa2 = SetAbstraction(ratios[1], radii[1], k, [128 + 3, 128, 128, 256])
        self.sa3 = _mlp([256 + 3, 256, out_dim])

    def config(self) -> dict:
        return {"kind": self.kind, "ratios": list(self.ratios), "radii": list(self.radii),
                "k": self.k, "out_dim": self.out_dim}

    @torch.no_grad()
    def geometry(self, points: torch.Tensor, normals: torch.Tensor) -> dict[str, torch.Tensor]:
        """The sampling and grouping indices of both levels (they depend on the cloud only).

        Cached per state by the training (:mod:`baselines.assemblerl2d.training`): FPS is a Python
        loop over centroids, the slowest part of a step otherwise.

        Returns
        -------
        geometry : dict
            ``fps1`` (b, m1), ``ball1`` (b, m1, k) into the cloud's points, ``fps2``
            (b, m2), ``ball2`` (b, m2, k) into the first level's centroids; int64.
        """
        pos = points * POS_SCALE
        fps1, ball1 = self.sa1.sample(pos)
        fps2, ball2 = self.sa2.sample(gather_points(pos, fps1))
        return {"fps1": fps1, "ball1": ball1, "fps2": fps2, "ball2": ball2}

    def forward(self, points: torch.Tensor, normals: torch.Tensor,
                geometry: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """``points``, ``normals`` (b, n, 3) float -> (b, out_dim) float.

        ``geometry``: :meth:`geometry` of these clouds, if cached (the same result).
        """
        g = self.geometry(points, normals) if geometry is None else geometry
        pos = points * POS_SCALE
        pos, x = self.sa1(pos, normals, g["fps1"], g["ball1"])
        pos, x = self.sa2(pos, x, g["fps2"], g["ball2"])
        return self.sa3(torch.cat([x, pos], dim=-1)).max(dim=1).values
