"""The two inputs of :mod:`baselines.viewmatch`: drawings pooled to the network's
resolution, and clouds splatted into depth and normal images by the view camera.

Both are in the drawing's image plane of the camera protocol (:mod:`builder.camera`):
a cloud rendered at azimuth ``a`` is pixel-aligned with the drawing of azimuth ``a``.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from builder import camera

#: Channels of a splat: coverage mask, depth, camera-frame normal (x, y, z).
SPLAT_CHANNELS = 5
#: Channels of a drawing: max-pooled and mean-pooled ink.
DRAWING_CHANNELS = 2
#: z-buffer key of a pixel no point lands on.
_NO_POINT = torch.iinfo(torch.int64).max


def drawing_input(image: np.ndarray, res: int) -> np.ndarray:
    """A line drawing as the network sees it.

    Parameters
    ----------
    image : (s, s) uint8
        Grey levels, white background (256 px in the view protocol).
    res : int
        Output resolution; must divide 256 for the protocol's drawings.

    Returns
    -------
    channels : (2, res, res) float32
        Ink (``1 - grey/255``) max-pooled (thin lines survive) and mean-pooled.
    """
    ink = 1.0 - np.asarray(image, dtype=np.float32) / 255.0
    s = ink.shape[0]
    if s % res or ink.shape[1] != s:

        f = max(1, -(-s // res))
        ink = cv2.resize(ink, (res * f, res * f), interpolation=cv2.INTER_AREA)
        s = res * f
    f = s // res
    blocks = ink.reshape(res, f, res, f)
    return np.stack([blocks.max(axis=(1, 3)), blocks.mean(axis=(1, 3))]).astype(np.float32)


class Splatter:
    """Cloud -> per-azimuth depth and normal images (z-buffered point splats).

    Parameters
    ----------
    res : int
        Image side in pixels: the protocol's 256 px camera scaled to ``res``.
    """

    def __init__(self, res: int):
        self.res = int(res)
        cam = camera.Camera(0.0)
        scale = self.res / cam.size
        self.focal = cam.focal * scale
        self.centre = cam.size / 2.0 * scale
        self._memo: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
        self._aranges: dict[tuple[int, str], torch.Tensor] = {}

    def _camera(self, azimuth: int) -> tuple[torch.Tensor, torch.Tensor]:
        got = self._memo.get(int(azimuth))
        if got is None:
            c = camera.Camera(float(azimuth))
            rot = torch.from_numpy(c.rotation.astype(np.float32))
            got = (rot, rot @ torch.from_numpy(c.eye.astype(np.float32)))
            self._memo[int(azimuth)] = got
        return got

    def cameras(self, azimuths: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Rotations ``(..., 3, 3)`` and offsets ``R @ eye`` ``(..., 3)`` float32 of azimuths."""
        a = np.asarray(azimuths, dtype=np.int64)
        flat = [self._camera(int(v)) for v in a.reshape(-1)]
        rot = torch.stack([r for r, _ in flat]).reshape(*a.shape, 3, 3)
        off = torch.stack([o for _, o in flat]).reshape(*a.shape, 3)
        return rot, off

    def splat(self, points: torch.Tensor, normals: torch.Tensor,
              azimuths: np.ndarray) -> torch.Tensor:
        """Depth and normal images of clouds, each at its own azimuths.

        Parameters
        ----------
        points, normals : (b, n, 3) float32
            Normalized furniture frame (the dataset's clouds).
        azimuths : (b, k) int
            Degrees, per cloud.

        Returns
        -------
        images : (b, k, 5, res, res) float32
            Channel 0: 1 where a point lands; 1: the nearest point's depth minus the
            camera distance, over the bounding radius (0 where empty); 2-4: its normal in
            camera coordinates (x right, y down, z forward). The nearest point of a pixel
            wins (ties: the lowest point index), so the result is order-independent.
        """
        b, n, _ = points.shape
        k = np.asarray(azimuths).shape[1]
        r = self.res
        dev = points.device
        rot, off = self.cameras(azimuths)  # (b, k, 3, 3), (b, k, 3)
        rot, off = rot.to(dev), off.to(dev)
        cam = torch.einsum("bnj,bkij->bkni", points, rot) - off[:, :, None, :]
        z = cam[..., 2]
        inv = self.focal / z
        u = torch.floor(cam[..., 0] * inv + self.centre).clamp_(0, r - 1)
        v = torch.floor(cam[..., 1] * inv + self.centre).clamp_(0, r - 1)
        tile = torch.arange(b * k, device=dev, dtype=u.dtype).reshape(b, k, 1) * (r * r)
        # exact in float32: pixel ids stay below 2**24 for the batch sizes used here
        pix = (tile + v * r + u).reshape(-1).long()
        z = z.reshape(-1)
        size = b * k * r * r
        # one z-buffer pass: a point's key orders by depth, then by index (float32 bits
        # of z made order-preserving as int32 in the high word, the point's index in the
        # low one), so each pixel's minimum key is its nearest, lowest-index point
        bits = z.view(torch.int32)
        bits = torch.where(bits < 0, bits ^ 0x7FFFFFFF, bits)
        key = (bits.long() << 32) | self._arange(b * k * n, dev)
        best = torch.full((size,), _NO_POINT, dtype=torch.long, device=dev).scatter_reduce_(
            0, pix, key, reduce="amin", include_self=True)
        # index_select / index_copy_ rather than advanced indexing: the same values, and
        # about a fifth of a call's time less on CPU (the environment's reward splats often)
        hit = torch.nonzero(best != _NO_POINT).reshape(-1)
        won = best.index_select(0, hit) & 0xFFFFFFFF  # (m,) index of each covered pixel's point
        view = won // n  # its (cloud, azimuth) tile; only the winners' normals are turned
        nrm = normals.reshape(b * n, 3).index_select(0, (view // k) * n + won % n)
        out = torch.zeros((SPLAT_CHANNELS, size), device=dev)
        out[0].index_fill_(0, hit, 1.0)
        out[1].index_copy_(
            0, hit, (z.index_select(0, won) - camera.DISTANCE) / camera.BOUND_RADIUS)
        turn = rot.reshape(b * k, 3, 3).index_select(0, view)
        out[2:].index_copy_(1, hit, torch.einsum("mj,mij->im", nrm, turn))
        return out.reshape(SPLAT_CHANNELS, b, k, r, r).permute(1, 2, 0, 3, 4).contiguous()

    def _arange(self, m: int, dev) -> torch.Tensor:
        """``torch.arange(m)`` on ``dev``, memoized (the point indices of a splat call)."""
        key = (m, str(dev))
        got = self._aranges.get(key)
        if got is None:
            if len(self._aranges) >= 16:
                self._aranges.clear()
            got = self._aranges[key] = torch.arange(m, device=dev)
        return got
