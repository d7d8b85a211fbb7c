"""The two-branch network of :mod:`baselines.viewmatch` (torch).

A drawing branch and a projection branch (plain conv stacks, stride 2, batch norm)
map their ``res x res`` inputs to ``width*4`` feature maps at ``res/8``; the maps of
the drawing and of one azimuth's projection are concatenated (they are pixel-aligned
by the camera protocol, so the fusion keeps space) and a small conv head gives that
azimuth's logit. The pair's logit pools the azimuths' logits: ``max`` (multi-view
CNN view pooling) or ``attention`` (softmax weights over azimuths from a learned
temperature, a soft max).
"""

from __future__ import annotations

import torch
from torch import nn

from baselines.viewmatch.render import DRAWING_CHANNELS, SPLAT_CHANNELS


def _stack(cin: int, width: int) -> nn.Sequential:
    """``(B, cin, r, r) -> (B, 4*width, r/8, r/8)``."""
    chans = [cin, width, 2 * width, 4 * width]
    layers: list[nn.Module] = []
    for a, b in zip(chans[:-1], chans[1:], strict=True):
        layers += [nn.Conv2d(a, b, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(b),
                   nn.ReLU(inplace=True)]
    layers += [nn.Conv2d(chans[-1], chans[-1], 3, padding=1, bias=False),
               nn.BatchNorm2d(chans[-1]), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class ViewMatchNet(nn.Module):
    """Drawing vs. per-azimuth projections -> one logit per azimuth, and pooled.

    Parameters
    ----------
    width : int
        Channels of the first conv layer of each branch (then x2, x4).
    pooling : ``"max"`` or ``"attention"``
    """

    def __init__(self, width: int = 16, pooling: str = "max"):
        super().__init__()
        if pooling not in ("max", "attention"):
            raise ValueError(f"pooling must be 'max' or 'attention', got {pooling!r}")
        self.pooling = pooling
        c = 4 * width
        self.drawing = _stack(DRAWING_CHANNELS, width)
        self.projection = _stack(SPLAT_CHANNELS, width)
        self.head = nn.Sequential(
            nn.Conv2d(2 * c, c, 1), nn.ReLU(inplace=True),
            nn.Conv2d(c, c, 3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.AdaptiveMaxPool2d(1), nn.Flatten(), nn.Linear(c, 1))
        # log temperature of the attention pooling (unused by max pooling)
        self.log_t = nn.Parameter(torch.zeros(()))

    def compare(self, drawing_maps: torch.Tensor, projection_maps: torch.Tensor) -> torch.Tensor:
        """Per-azimuth logits.

        Parameters
        ----------
        drawing_maps : (b, c, h, w) float32
        projection_maps : (b, k, c, h, w) float32

        Returns
        -------
        logits : (b, k) float32
        """
        b, k = projection_maps.shape[:2]
        d = drawing_maps[:, None].expand(-1, k, -1, -1, -1)
        x = torch.cat([d, projection_maps], dim=2).flatten(0, 1)
        return self.head(x).reshape(b, k)

    def pool(self, logits: torch.Tensor) -> torch.Tensor:
        """``(b, k) -> (b,)``: the pair's logit from its azimuths' logits."""
        if self.pooling == "max":
            return logits.max(dim=1).values
        t = self.log_t.exp()
        w = torch.softmax(logits / t, dim=1)
        return (w * logits).sum(dim=1)

    def forward(self, drawings: torch.Tensor, splats: torch.Tensor) -> torch.Tensor:
        """Pooled logits ``(b,)`` of drawings ``(b, 2, r, r)`` and splats ``(b, k, 5, r, r)``."""
        b, k = splats.shape[:2]
        p = self.projection(splats.flatten(0, 1))
        p = p.reshape(b, k, *p.shape[1:])
        return self.pool(self.compare(self.drawing(drawings), p))
