"""``silhouette``: a geometric, training-free conformity score.

The drawing's filled silhouette (its lines' outer contours, filled with cv2) is
compared with the point cloud's silhouette rendered by the view camera
(:class:`builder.camera.Camera`) at every azimuth of the split's views: points are
projected and splatted, dilated and closed into a surface, and its outer contours
filled the same way. The score is the best IoU over azimuths: a conforming cloud has
a view that covers the drawing exactly; an incomplete one leaves part of it uncovered,
a misassembled one spills over.

Masks are compared at 64x64: the drawing is max-pooled from 256 px (thin legs survive
as they do in the splatted cloud), and all azimuths of a cloud form one stacked image,
so a cloud costs a few cv2 calls. A cloud's masks are bit-packed and memoized per
dataset, so tasks evaluated on the same split share them.
"""

from __future__ import annotations

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from benchmark.data import PairSet
from benchmark.interfaces import Baseline
from benchmark.progress import track
from benchmark.registry import register_baseline
from builder import camera
from builder.cache import LRUCache

RES = 64
DILATE = 3
CLOSE = 5
#: Empty border around each tile of the stacked image; wider than the morphology reach.
_PAD = 6
#: Memory bound of the memoized cloud masks (~46 kB per cloud at 90 azimuths).
MASK_CACHE_BYTES = 512 << 20


def _ellipse(k: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))


def _fill_outer(mask: np.ndarray) -> np.ndarray:
    """Fill the outer contours of a binary ``uint8`` image (0/255), holes included."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = np.zeros_like(mask)
    cv2.drawContours(out, contours, -1, 255, thickness=cv2.FILLED)
    return out


def drawing_mask(image: np.ndarray, res: int = RES, ink: int = 200) -> np.ndarray:
    """The filled silhouette of a line drawing, max-pooled to ``res``.

    Parameters
    ----------
    image : (s, s) uint8
        Grey levels, white background, dark lines (256 px in the view protocol).

    Returns
    -------
    mask : (res, res) bool
    """
    lines = np.where(image < ink, 255, 0).astype(np.uint8)
    lines = cv2.morphologyEx(lines, cv2.MORPH_CLOSE, _ellipse(3))  # bridge antialiasing gaps
    filled = _fill_outer(lines)
    f = max(1, -(-max(image.shape[:2]) // res))
    if filled.shape != (res * f, res * f):  # not the protocol's 256 px: fit the pooling grid
        filled = cv2.resize(filled, (res * f, res * f), interpolation=cv2.INTER_NEAREST)
    return filled.reshape(res, f, res, f).max(axis=(1, 3)) > 0


class CloudRenderer:
    """Filled silhouettes of clouds at fixed azimuths (the view protocol's camera).

    Parameters
    ----------
    azimuths : (a,) int
    res : int
        Mask resolution (the drawings' 256 px scaled down).
    dilate, close : int
        Kernel sizes (pixels at ``res``) that turn splatted points into a surface.
    """

    def __init__(self, azimuths, res: int = RES, dilate: int = DILATE, close: int = CLOSE):
        cams = [camera.Camera(float(a)) for a in azimuths]
        self.azimuths = np.asarray(azimuths)
        rot = np.stack([c.rotation for c in cams])  # (a, 3, 3)
        eye = np.stack([c.eye for c in cams])  # (a, 3)
        self.res = res
        scale = res / cams[0].size
        self._f = cams[0].focal * scale
        self._c = cams[0].size / 2.0 * scale
        # Camera.to_camera at every azimuth at once: p @ R_a.T - R_a @ eye_a
        self._rot_t = np.concatenate(list(rot), axis=0).T.astype(np.float32)  # (3, 3a)
        self._offset = np.einsum("aij,aj->ai", rot, eye).astype(np.float32)[None]
        self._tile_row = (np.arange(len(cams)) * (res + 2 * _PAD))[None, :]
        self.k_dilate = _ellipse(dilate)
        self.k_close = _ellipse(close)

    def masks(self, points: np.ndarray) -> np.ndarray:
        """Filled silhouettes of one cloud at every azimuth.

        Parameters
        ----------
        points : (m, 3) float32

        Returns
        -------
        masks : (a, res, res) bool
        """
        a, r, side = len(self.azimuths), self.res, self.res + 2 * _PAD
        p = np.asarray(points, dtype=np.float32)
        cam = (p @ self._rot_t).reshape(len(p), a, 3) - self._offset
        inv_z = 1.0 / cam[:, :, 2]
        # pinhole as Camera.project, at mask scale; with the clip, truncation = floor
        iu = np.clip((self._f * cam[:, :, 0] * inv_z + self._c).astype(np.int32), 0, r - 1)
        iv = np.clip((self._f * cam[:, :, 1] * inv_z + self._c).astype(np.int32), 0, r - 1)
        canvas = np.zeros(a * side * side, np.uint8)
        canvas[(self._tile_row + iv + _PAD) * side + iu + _PAD] = 255
        stack = canvas.reshape(a * side, side)
        stack = cv2.dilate(stack, self.k_dilate)
        stack = cv2.morphologyEx(stack, cv2.MORPH_CLOSE, self.k_close)
        stack = _fill_outer(stack).reshape(a, side, side)
        return stack[:, _PAD : _PAD + r, _PAD : _PAD + r] > 0


def pack(masks: np.ndarray) -> np.ndarray:
    """Bit-pack masks ``(..., res, res) bool`` into ``(..., res*res/64) uint64`` words."""
    flat = masks.reshape(*masks.shape[:-2], -1)
    return np.packbits(flat, axis=-1).view(np.uint64)


def best_iou(cloud_bits: np.ndarray, drawing_bits: np.ndarray) -> np.ndarray:
    """Best IoU over azimuths between each drawing and a cloud's silhouettes.

    Parameters
    ----------
    cloud_bits : (a, w) uint64
        Packed silhouettes of one cloud (:func:`pack`).
    drawing_bits : (k, w) uint64
        Packed drawing silhouettes.

    Returns
    -------
    iou : (k,) float64
    """
    area_c = np.bitwise_count(cloud_bits).sum(axis=-1, dtype=np.int64)  # (a,)
    area_d = np.bitwise_count(drawing_bits).sum(axis=-1, dtype=np.int64)  # (k,)
    inter = np.bitwise_count(cloud_bits[:, None, :] & drawing_bits[None]).sum(
        axis=-1, dtype=np.int64)  # (a, k)
    union = area_c[:, None] + area_d[None, :] - inter
    iou = np.divide(inter, union, out=np.zeros(inter.shape), where=union > 0)
    return iou.max(axis=0)


@register_baseline("silhouette")
class Silhouette(Baseline):
    """Best silhouette IoU between the drawing and the cloud over the split's azimuths."""

    description = "best IoU of filled silhouettes over the split's view azimuths"

    def predict(self, pairs: PairSet) -> np.ndarray:
        data = pairs.data
        azimuths = data.azimuths(pairs.split)
        renderer = CloudRenderer(azimuths)
        frame = pairs.frame
        dmemo = data.memo.setdefault(("silhouette-drawing", RES), {})
        cmemo = data.memo.setdefault(
            ("silhouette-cloud", RES, DILATE, CLOSE, tuple(azimuths)), LRUCache(MASK_CACHE_BYTES))
        view_ids = frame["view_id"].to_numpy()
        for v in dict.fromkeys(view_ids):
            if v not in dmemo:
                dmemo[v] = pack(drawing_mask(data.image(v)))
        state_ids, rows_of = pairs.rows_by_state()
        todo = [s for s in state_ids if cmemo.get(s) is None]
        pts, _ = data.clouds(todo) if todo else (None, None)
        fresh = dict(zip(todo, range(len(todo)), strict=True))
        scores = np.empty(len(pairs), np.float64)
        with threadpool_limits(1):  # tiny products: BLAS threads only add contention
            for i in track(range(len(state_ids)), f"silhouette ({pairs.task})", len(state_ids)):
                s = state_ids[i]
                bits = cmemo.get(s)
                if bits is None:
                    bits = pack(renderer.masks(pts[fresh[s]]))
                    cmemo.put(s, bits)
                rows = rows_of[i]
                scores[rows] = best_iou(bits, np.stack([dmemo[v] for v in view_ids[rows]]))
        return scores

    def config(self) -> dict:
        return {"resolution": RES, "dilate": DILATE, "close": CLOSE,
                "azimuths": "every azimuth of the split's views"}
