"""Rigid transforms and small geometric helpers shared by every stage.

Poses are ``(4, 4) float64`` homogeneous matrices; quaternions follow MuJoCo's
``w x y z`` order.
"""

from __future__ import annotations

import hashlib

import numpy as np


def quat_to_matrix(quat) -> np.ndarray:
    """Rotation matrix of a ``w x y z`` quaternion (normalised first).

    Parameters
    ----------
    quat : (4,) float
        Quaternion, scalar first.

    Returns
    -------
    rot : (3, 3) float64
    """
    w, x, y, z = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """``w x y z`` quaternion of a rotation matrix, with ``w >= 0``.

    Parameters
    ----------
    rot : (3, 3) float

    Returns
    -------
    quat : (4,) float64
    """
    m = np.asarray(rot, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def pose(position=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """Homogeneous pose from a position and a ``w x y z`` quaternion.

    Returns
    -------
    pose : (4, 4) float64
    """
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(quat)
    out[:3, 3] = np.asarray(position, dtype=np.float64)
    return out


def rot_z(degrees: float) -> np.ndarray:
    """Pose of a rotation by ``degrees`` about +z.

    Returns
    -------
    pose : (4, 4) float64
    """
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    # exact zeros/ones at multiples of 90 degrees keep poses bit-stable
    out[np.abs(out) < 1e-15] = 0.0
    return out


def invert(p: np.ndarray) -> np.ndarray:
    """Inverse of a rigid pose.

    Parameters
    ----------
    p : (4, 4) float64

    Returns
    -------
    inv : (4, 4) float64
    """
    # not np.eye: this runs ~50,000 times a furniture in the enumeration
    out = np.empty((4, 4))
    r = p[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ p[:3, 3]
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def transform_points(p: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply pose ``p`` to points.

    Parameters
    ----------
    p : (4, 4) float64
    points : (n, 3) float64

    Returns
    -------
    moved : (n, 3) float64
    """
    return points @ p[:3, :3].T + p[:3, 3]


def rotation_angle(r1: np.ndarray, r2: np.ndarray) -> float:
    """Angle in degrees of the rotation taking ``r1`` to ``r2`` (both (3, 3))."""
    c = (np.trace(r1.T @ r2) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def stable_seed(*keys: object) -> int:
    """A 64-bit seed from stable keys (never Python's ``hash()``, which is salted per process)."""
    text = "\x1f".join(str(k) for k in keys)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def rng_for(*keys: object) -> np.random.Generator:
    """A ``numpy.random.Generator`` seeded from stable keys (version seed, furniture, purpose)."""
    return np.random.Generator(np.random.PCG64(stable_seed(*keys)))
