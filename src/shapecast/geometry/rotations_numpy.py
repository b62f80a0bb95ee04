"""Rotation conversions in numpy float64, for small CPU batches where a call's fixed cost dominates.

The torch functions of ``shapecast.geometry.rotations`` (roma's) are the reference and run on any
device, differentiably; on a 50-frame window of 24 joints each of their calls costs a few
microseconds of dispatch, and these cost 2-4x less (the streaming forecast's fast path,
``training.stream``). Same names and conventions: ``rotvec`` axis-angle (..., 3) in radians,
``rotmat`` (..., 3, 3) acting on column vectors. tests/test_geometry_rotations.py holds them to scipy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotvec_to_rotmat", "rotmat_to_rotvec", "shortest_arc", "unit"]


def rotvec_to_rotmat(rv: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle -> (..., 3, 3) (Rodrigues)."""
    theta = np.sqrt((rv * rv).sum(-1))[..., None, None]
    k = np.zeros((*rv.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -rv[..., 2], rv[..., 1], -rv[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    small = theta < 1e-6  # Taylor terms: sin(t)/t ~ 1 - t^2/6, (1 - cos t)/t^2 ~ 1/2 - t^2/24
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1 - theta**2 / 6, np.sin(t) / t)
    b = np.where(small, 0.5 - theta**2 / 24, (1 - np.cos(t)) / t**2)
    return np.eye(3) + a * k + b * (k @ k)


def rotmat_to_rotvec(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) axis-angle, angle in [0, pi]: from the skew part and the trace, and
    for angles over ~150 deg (where the skew part loses the axis) through the quaternion of the
    largest of its four candidate components, as roma does everywhere."""
    v = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)  # 2 sin(t) axis
    cos = 0.5 * (m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2] - 1)
    sin2 = np.sqrt((v * v).sum(-1))  # 2 sin(t)
    angle = np.arctan2(0.5 * sin2, cos)
    out = v * np.where(sin2 < 1e-12, 0.5, angle / np.maximum(sin2, 1e-300))[..., None]  # t / (2 sin t) -> 1/2 at 0
    far = cos < -0.85
    if far.any():
        out[far] = _rotmat_to_rotvec_far(m[far])
    return out


def _rotmat_to_rotvec_far(m: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N, 3): the quaternion way (x, y, z, w from the largest of 4 q_i^2)."""
    d = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], -1)
    cand = np.concatenate([1 + 2 * d - d.sum(-1, keepdims=True), 1 + d.sum(-1, keepdims=True)], -1)  # 4 q_i^2
    sym = m + np.swapaxes(m, -1, -2)
    skew = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], -1)
    q = np.zeros((len(m), 4))
    for n, i in enumerate(cand.argmax(-1)):
        if i == 3:
            q[n] = [*skew[n], cand[n, 3]]
        else:
            q[n, :3], q[n, 3] = sym[n, i], skew[n, i]
            q[n, i] = cand[n, i]
    q /= np.sqrt((q * q).sum(-1, keepdims=True))
    q[q[:, 3] < 0] *= -1  # w >= 0: angle in [0, pi]
    s = np.sqrt((q[:, :3] ** 2).sum(-1))
    return q[:, :3] * (2 * np.arctan2(s, q[:, 3]) / np.maximum(s, 1e-300))[:, None]


def unit(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> unit vectors (a zero vector stays ~zero)."""
    return v / np.maximum(np.sqrt((v * v).sum(-1, keepdims=True)), 1e-9)  # retarget.canonical's _EPS


def shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) the smallest rotation taking a onto b (``retarget.canonical.shortest_arc_batch``)."""
    a, b = unit(a), unit(b)
    v = np.cross(a, b)
    c = (a * b).sum(-1)[..., None, None]
    k = np.zeros((*v.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    return np.eye(3) + k + (k @ k) / np.maximum(1 + c, 1e-6)
