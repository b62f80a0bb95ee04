"""Rotation kernels for numba: one rotation per call, for compiled loops over the frames and joints
of a small CPU batch, where a vectorised call's fixed cost dominates (the streaming forecast's fast
path, ``forecast.steps_numba``, and the causal video fit, ``video.fit_terms_numba``); and one pose's
forward kinematics built on them (``forward_kinematics``, ``geometry.forward_kinematics``' twin).

The torch functions of ``shapecast.geometry.rotations`` (roma's) are the reference and run on any
device, differentiably. Same names and conventions: ``rotvec`` axis-angle (3,) in radians,
``rotmat`` (3, 3) acting on column vectors, float64. Each kernel writes its result into ``out``
(nothing is allocated inside a caller's loop), which may be one of its inputs: it reads all of
them first (which also lets the compiler keep them in registers: a 3x3 product costs 5-8 ns,
against ~45 for one that re-reads its inputs after each store, measured). They are ``numba.njit`` functions,
callable from Python on numpy arrays as well.
tests/test_geometry_rotations.py holds them to scipy and to geometry.rotations.

numba's cache (``cache=True``) keys a compiled function on its own source file only: after an edit
here, a cached kernel of another module that calls these (``forecast.steps_numba``, ``forecast.stream``)
keeps the old code until its own file changes or its ``__pycache__`` entries are deleted.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "rotvec_to_rotmat",
    "rotmat_to_rotvec",
    "rotvec_slerp",
    "shortest_arc",
    "unit",
    "cross",
    "matmul",
    "matmul_tn",
    "matvec",
    "matvec_tn",
    "rotvec_to_rotmat_vjp",
    "forward_kinematics",
]

_EPS = 1e-9  # retarget.canonical's: a zero vector stays ~zero


@numba.njit(cache=True, nogil=True)
def unit(v, out):
    """(3,) -> out (3,) the unit vector (a zero vector stays ~zero; out may be v)."""
    n = max(np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), _EPS)
    out[0], out[1], out[2] = v[0] / n, v[1] / n, v[2] / n


@numba.njit(cache=True, nogil=True)
def cross(a, b, out):
    """(3,) x (3,) -> out (3,)."""
    out[0], out[1], out[2] = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@numba.njit(cache=True, nogil=True)
def _matmul_entries(a00, a01, a02, a10, a11, a12, a20, a21, a22, b, out):
    """(3, 3) A @ b -> out (3, 3), A given by its entries (read before out is written: out may be b)."""
    b00, b01, b02 = b[0, 0], b[0, 1], b[0, 2]
    b10, b11, b12 = b[1, 0], b[1, 1], b[1, 2]
    b20, b21, b22 = b[2, 0], b[2, 1], b[2, 2]
    out[0, 0], out[0, 1], out[0, 2] = (
        a00 * b00 + a01 * b10 + a02 * b20,
        a00 * b01 + a01 * b11 + a02 * b21,
        a00 * b02 + a01 * b12 + a02 * b22,
    )
    out[1, 0], out[1, 1], out[1, 2] = (
        a10 * b00 + a11 * b10 + a12 * b20,
        a10 * b01 + a11 * b11 + a12 * b21,
        a10 * b02 + a11 * b12 + a12 * b22,
    )
    out[2, 0], out[2, 1], out[2, 2] = (
        a20 * b00 + a21 * b10 + a22 * b20,
        a20 * b01 + a21 * b11 + a22 * b21,
        a20 * b02 + a21 * b12 + a22 * b22,
    )


@numba.njit(cache=True, nogil=True)
def matmul(a, b, out):
    """(3, 3) a @ b -> out (3, 3)."""
    _matmul_entries(a[0, 0], a[0, 1], a[0, 2], a[1, 0], a[1, 1], a[1, 2], a[2, 0], a[2, 1], a[2, 2], b, out)


@numba.njit(cache=True, nogil=True)
def matmul_tn(a, b, out):
    """(3, 3) a^T @ b -> out (3, 3)."""
    _matmul_entries(a[0, 0], a[1, 0], a[2, 0], a[0, 1], a[1, 1], a[2, 1], a[0, 2], a[1, 2], a[2, 2], b, out)


@numba.njit(cache=True, nogil=True)
def matvec(m, v, out):
    """(3, 3) m @ (3,) v -> out (3,)."""
    x, y, z = v[0], v[1], v[2]
    out[0], out[1], out[2] = (
        m[0, 0] * x + m[0, 1] * y + m[0, 2] * z,
        m[1, 0] * x + m[1, 1] * y + m[1, 2] * z,
        m[2, 0] * x + m[2, 1] * y + m[2, 2] * z,
    )


@numba.njit(cache=True, nogil=True)
def matvec_tn(m, v, out):
    """(3, 3) m^T @ (3,) v -> out (3,)."""
    x, y, z = v[0], v[1], v[2]
    out[0], out[1], out[2] = (
        m[0, 0] * x + m[1, 0] * y + m[2, 0] * z,
        m[0, 1] * x + m[1, 1] * y + m[2, 1] * z,
        m[0, 2] * x + m[1, 2] * y + m[2, 2] * z,
    )


@numba.njit(cache=True, nogil=True)
def rotvec_to_rotmat(rv, out):
    """(3,) axis-angle -> out (3, 3) (Rodrigues: I + a K + b K^2, K the cross-product matrix)."""
    x, y, z = rv[0], rv[1], rv[2]
    t2 = x * x + y * y + z * z
    theta = np.sqrt(t2)
    if theta < 1e-6:  # Taylor terms: sin(t)/t ~ 1 - t^2/6, (1 - cos t)/t^2 ~ 1/2 - t^2/24
        a, b = 1 - t2 / 6, 0.5 - t2 / 24
    else:
        a, b = np.sin(theta) / theta, (1 - np.cos(theta)) / t2
    # K^2 = v v^T - |v|^2 I
    out[0, 0] = 1 - b * (y * y + z * z)
    out[1, 1] = 1 - b * (x * x + z * z)
    out[2, 2] = 1 - b * (x * x + y * y)
    out[0, 1], out[1, 0] = b * x * y - a * z, b * x * y + a * z
    out[0, 2], out[2, 0] = b * x * z + a * y, b * x * z - a * y
    out[1, 2], out[2, 1] = b * y * z - a * x, b * y * z + a * x


@numba.njit(cache=True, nogil=True)
def rotvec_to_rotmat_vjp(rv, g, out):
    """(3,) axis-angle, (3, 3) g = dL/dR of ``rotvec_to_rotmat``'s R -> out (3,) dL/d rv (reverse
    mode through R = I + a K + b K^2, a = sin(t)/t, b = (1 - cos t)/t^2: dR/dv_i = a'/t v_i K + a E_i
    + b'/t v_i K^2 + b (e_i v^T + v e_i^T - 2 v_i I), E_i the cross-product matrix of e_i; out may be rv)."""
    x, y, z = rv[0], rv[1], rv[2]
    t2 = x * x + y * y + z * z
    theta = np.sqrt(t2)
    if theta < 1e-6:  # as rotvec_to_rotmat
        a, b = 1 - t2 / 6, 0.5 - t2 / 24
    else:
        a, b = np.sin(theta) / theta, (1 - np.cos(theta)) / t2
    if theta < 1e-2:  # a'/t, b'/t lose digits to cancellation near 0: their Taylor series
        da, db = -1 / 3 + t2 / 30 - t2 * t2 / 840, -1 / 12 + t2 / 180 - t2 * t2 / 6720
    else:
        da = (theta * np.cos(theta) - np.sin(theta)) / (t2 * theta)
        db = (theta * np.sin(theta) - 2 * (1 - np.cos(theta))) / (t2 * t2)
    wx, wy, wz = g[2, 1] - g[1, 2], g[0, 2] - g[2, 0], g[1, 0] - g[0, 1]  # <g, E_i>
    gv0 = g[0, 0] * x + g[0, 1] * y + g[0, 2] * z  # g v
    gv1 = g[1, 0] * x + g[1, 1] * y + g[1, 2] * z
    gv2 = g[2, 0] * x + g[2, 1] * y + g[2, 2] * z
    gtv0 = g[0, 0] * x + g[1, 0] * y + g[2, 0] * z  # g^T v
    gtv1 = g[0, 1] * x + g[1, 1] * y + g[2, 1] * z
    gtv2 = g[0, 2] * x + g[1, 2] * y + g[2, 2] * z
    tr = g[0, 0] + g[1, 1] + g[2, 2]
    s_k = x * wx + y * wy + z * wz  # <g, K>
    s_k2 = x * gv0 + y * gv1 + z * gv2 - t2 * tr  # <g, K^2> = v^T g v - |v|^2 tr(g)
    c = da * s_k + db * s_k2 - 2 * b * tr
    out[0] = c * x + a * wx + b * (gv0 + gtv0)
    out[1] = c * y + a * wy + b * (gv1 + gtv1)
    out[2] = c * z + a * wz + b * (gv2 + gtv2)


@numba.njit(cache=True, nogil=True)
def rotmat_to_rotvec(m, out):
    """(3, 3) -> out (3,) axis-angle, angle in [0, pi]: from the skew part and the trace, and for
    angles over ~150 deg (where the skew part loses the axis) through the quaternion of the largest
    of its four candidate components, as roma does everywhere."""
    vx, vy, vz = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]  # 2 sin(t) axis
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    cos = 0.5 * (trace - 1)
    if cos >= -0.85:
        sin2 = np.sqrt(vx * vx + vy * vy + vz * vz)  # 2 sin(t)
        s = 0.5 if sin2 < 1e-12 else np.arctan2(0.5 * sin2, cos) / sin2  # t / (2 sin t) -> 1/2 at 0
        out[0], out[1], out[2] = vx * s, vy * s, vz * s
        return
    # 4 q_i^2 for x, y, z, w; the largest is far from zero, so its component divides safely.
    c0, c1, c2, c3 = 1 + 2 * m[0, 0] - trace, 1 + 2 * m[1, 1] - trace, 1 + 2 * m[2, 2] - trace, 1 + trace
    best = max(c0, c1, c2, c3)
    if c0 == best:
        qx, qy, qz, qw = c0, m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], vx
    elif c1 == best:
        qx, qy, qz, qw = m[1, 0] + m[0, 1], c1, m[1, 2] + m[2, 1], vy
    elif c2 == best:
        qx, qy, qz, qw = m[2, 0] + m[0, 2], m[2, 1] + m[1, 2], c2, vz
    else:
        qx, qy, qz, qw = vx, vy, vz, c3
    if qw < 0:  # w >= 0: angle in [0, pi]
        qx, qy, qz, qw = -qx, -qy, -qz, -qw
    n = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    s = np.sqrt(qx * qx + qy * qy + qz * qz) / n
    k = 2 * np.arctan2(s, qw / n) / max(s, 1e-300) / n
    out[0], out[1], out[2] = qx * k, qy * k, qz * k


@numba.njit(cache=True, nogil=True)
def _sinc(x):
    """sin(x) / x (roma's sinc, in float64)."""
    return 1 - x * x / 6 if abs(x) < 1e-4 else np.sin(x) / x


@numba.njit(cache=True, nogil=True)
def rotvec_slerp(r0, r1, t, out):
    """(3,), (3,) axis-angle, weight t -> out (3,): the geodesic interpolation, shortest path
    (``geometry.rotations.rotvec_slerp``: through unit quaternions, angle of the result in [0, pi])."""
    n0, n1 = np.sqrt(r0[0] ** 2 + r0[1] ** 2 + r0[2] ** 2), np.sqrt(r1[0] ** 2 + r1[1] ** 2 + r1[2] ** 2)
    s0, s1 = 0.5 * _sinc(0.5 * n0), 0.5 * _sinc(0.5 * n1)
    a = (s0 * r0[0], s0 * r0[1], s0 * r0[2], np.cos(0.5 * n0))
    b = (s1 * r1[0], s1 * r1[1], s1 * r1[2], np.cos(0.5 * n1))
    dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    sign = -1.0 if dot < 0 else 1.0
    omega = np.arccos(min(abs(dot), 1.0))
    sin_omega = np.sin(omega)
    if sin_omega < 1e-6:
        w0, w1 = 1 - t, t * sign
    else:
        w0, w1 = np.sin((1 - t) * omega) / sin_omega, np.sin(t * omega) / sin_omega * sign
    q0, q1, q2, q3 = w0 * a[0] + w1 * b[0], w0 * a[1] + w1 * b[1], w0 * a[2] + w1 * b[2], w0 * a[3] + w1 * b[3]
    if not q3 > 0:  # roma's sign: w > 0
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    n = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    s = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2) / n
    half = np.arctan2(s, q3 / n)
    k = 2 / _sinc(half) / n  # 2 half / sin(half), on the normalised quaternion
    out[0], out[1], out[2] = q0 * k, q1 * k, q2 * k


@numba.njit(cache=True, nogil=True)
def shortest_arc(a, b, out):
    """(3,), (3,) directions -> out (3, 3) the smallest rotation taking a onto b
    (``retarget.canonical.shortest_arc_batch``: I + K + K^2 / (1 + cos), K the cross matrix of a x b)."""
    na = max(np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), _EPS)
    nb = max(np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]), _EPS)
    ax, ay, az, bx, by, bz = a[0] / na, a[1] / na, a[2] / na, b[0] / nb, b[1] / nb, b[2] / nb
    x, y, z = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    f = 1 / max(1 + ax * bx + ay * by + az * bz, 1e-6)
    out[0, 0] = 1 - f * (y * y + z * z)
    out[1, 1] = 1 - f * (x * x + z * z)
    out[2, 2] = 1 - f * (x * x + y * y)
    out[0, 1], out[1, 0] = f * x * y - z, f * x * y + z
    out[0, 2], out[2, 0] = f * x * z + y, f * x * z - y
    out[1, 2], out[2, 1] = f * y * z - x, f * y * z + x


@numba.njit(cache=True, nogil=True)
def forward_kinematics(rotvec, offsets, parents, local, glob, pos):
    """One pose: rotvec (J, 3) float64 local axis-angle, offsets (J, 3) of each joint from its
    parent, parents (J,) int64 (each before its joint; the root's unused) -> local, glob (J, 3, 3)
    the local and global rotations and pos (J, 3) the joints, the root at offsets[0]."""
    v = np.empty(3)
    for j in range(rotvec.shape[0]):
        rotvec_to_rotmat(rotvec[j], local[j])
        if j == 0:
            glob[0] = local[0]
            pos[0] = offsets[0]
            continue
        p = parents[j]
        matmul(glob[p], local[j], glob[j])
        matvec(glob[p], offsets[j], v)
        pos[j, 0], pos[j, 1], pos[j, 2] = pos[p, 0] + v[0], pos[p, 1] + v[1], pos[p, 2] + v[2]
