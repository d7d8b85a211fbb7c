"""The camera protocol of the manual-like views (reproducible from the dataset card).

- The furniture is first normalized (:attr:`Furniture.normalization`): assembled
  bounding-box centre at the origin, longest side 0.5 m, +z up.
- The camera looks at the origin from azimuth ``phi`` (degrees from +x towards +y,
  counter-clockwise seen from above) and the fixed elevation of the thesis' camera
  at (2, 2, 2) looking at (0, 0, 0.5): ``atan2(1.5, 2*sqrt(2)) = 27.94 deg``, at the
  same distance ``|(2, 2, 1.5)| = 3.2016 m``; up is +z; a pinhole projection.
- Framing is the same for every furniture and azimuth: the focal length makes the
  sphere that bounds any normalized furniture (radius ``0.25*sqrt(3)``) fill the
  image up to a margin, so the whole furniture is always in view.
- Train/val furniture get azimuths 0..359, test furniture 0..89 (front views), 1 deg
  steps.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from builder.errors import ConfigError

ELEVATION_DEG = math.degrees(math.atan2(1.5, 2.0 * math.sqrt(2.0)))
DISTANCE = math.sqrt(2.0**2 + 2.0**2 + 1.5**2)
#: Radius of the sphere bounding any furniture whose longest side is 0.5 m.
BOUND_RADIUS = 0.25 * math.sqrt(3.0)
SIZE = 256
MARGIN = 0.04


def view_azimuths(split: str) -> list[int]:
    """Azimuths (degrees) rendered for a split: 360 for train/val, 90 front views for test."""
    return list(range(90)) if split == "test" else list(range(360))


@dataclass(frozen=True)
class Camera:
    """A pinhole camera of the view protocol.

    Pixel coordinates: ``u`` to the right, ``v`` down, origin at the top-left
    pixel's corner (pixel centres at ``i + 0.5``).
    """

    azimuth: float
    elevation: float = ELEVATION_DEG
    distance: float = DISTANCE
    size: int = SIZE
    margin: float = MARGIN

    def __post_init__(self):
        # a NaN angle draws a blank picture without complaint: refuse it here, for every caller
        for name in ("azimuth", "elevation", "distance", "margin"):
            if not math.isfinite(getattr(self, name)):

                raise ConfigError(f"camera {name} must be finite, got {getattr(self, name)!r}")

    @functools.cached_property
    def eye(self) -> np.ndarray:
        """``(3,) float64`` camera centre in the normalized furniture frame."""
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        ce = math.cos(e)
        return self.distance * np.array([ce * math.cos(a), ce * math.sin(a), math.sin(e)])

    @functools.cached_property
    def rotation(self) -> np.ndarray:
        """``(3, 3) float64`` world-to-camera rotation; rows are right, down, forward."""
        forward = -self.eye / np.linalg.norm(self.eye)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        return np.stack([right, down, forward])

    @functools.cached_property
    def focal(self) -> float:
        """Focal length in pixels."""
        half = math.asin(BOUND_RADIUS / self.distance)
        return (self.size / 2.0) * (1.0 - 2.0 * self.margin) / math.tan(half)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Points in camera coordinates (x right, y down, z forward = depth).

        Parameters
        ----------
        points : (n, 3) float64

        Returns
        -------
        cam : (n, 3) float64
        """
        return (points - self.eye) @ self.rotation.T

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates and depth of points.

        Parameters
        ----------
        points : (n, 3) float64

        Returns
        -------
        pixels : (n, 2) float64
        depth : (n,) float64
        """
        cam = self.to_camera(points)
        z = cam[:, 2]
        uv = self.focal * cam[:, :2] / z[:, None] + self.size / 2.0
        return uv, z

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions through pixel coordinates.

        Parameters
        ----------
        pixels : (n, 2) float64

        Returns
        -------
        origins : (n, 3) float64
        directions : (n, 3) float64
        """
        xy = (np.asarray(pixels, dtype=np.float64) - self.size / 2.0) / self.focal
        d = np.column_stack([xy, np.ones(len(xy))]) @ self.rotation
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.broadcast_to(self.eye, d.shape).copy(), d
