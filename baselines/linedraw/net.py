"""The line network: surfel images of a cloud in, the drawing's line pixels out.

Fully convolutional, so it trains on crops and runs on any side divisible by 4. The
input is pixel-unshuffled to half resolution (a 2x2 block of the 256 px splat per
position, so thin lines keep their place), a dilated branch at quarter resolution adds
context (about 34 px: enough to tell a box's crease from the noise of a sparse splat),
and a pixel shuffle brings the logits back to full resolution.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from baselines.linedraw.splat import CHANNELS


def _cbr(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class LineNet(nn.Module):
    """``(b, 6, s, s)`` float32 surfel images -> ``(b, 1, s, s)`` float32 line logits.

    Parameters
    ----------
    width : int
        Channels at half resolution (even).
    """

    def __init__(self, width: int = 32):
        super().__init__()
        c = int(width)
        self.inp = nn.Sequential(nn.PixelUnshuffle(2), _cbr(4 * CHANNELS, c))
        self.ctx = nn.Sequential(_cbr(c, c, 2), _cbr(c, c, dilation=2), _cbr(c, c, dilation=4))
        self.mix = nn.Sequential(nn.Conv2d(2 * c, c, 1), nn.BatchNorm2d(c), nn.ReLU(inplace=True),
                                 _cbr(c, c // 2))
        self.out = nn.Sequential(nn.Conv2d(c // 2, 4, 1), nn.PixelShuffle(2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.inp(x)
        z = F.interpolate(self.ctx(a), scale_factor=2, mode="bilinear", align_corners=False)
        return self.out(self.mix(torch.cat([z, a], 1)))
