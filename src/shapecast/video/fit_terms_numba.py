"""The compiled twin of ``video.fit_terms``: the causal fit's one-frame objective, its gradient and
its Adam steps as numba kernels in float64 (``video.causal_fit``; a torch autograd graph of the same
objective is ~1000 tiny ops a step, whose dispatch is the whole of its cost).

Each term of ``fit_terms`` has its kernel here, under the same name, giving its value and its
gradient with respect to its input (written by hand, reverse mode): ``position_term``,
``reprojection_term`` (its depth clamp at ``MIN_DEPTH_M``, its depth scale held constant),
``direction_term``, ``depth_order_term``, ``head_term`` (summed by ``data_terms``); ``accel_term``,
``rot_velocity_term``, ``root_velocity_term`` against the two frames fitted before it, per frame of
video across skipped frames (``causal_temporal_terms``); ``limits_term``, ``rest_term``,
``twist_term``, ``pose_prior_term`` (the prior's best component; ``pose_terms``). ``objective`` sums
them, with the same weights, Huber and relu, and takes the gradient back through the hip centring,
SMPL's forward kinematics and Rodrigues' rotations (``body``, ``body_vjp``; ``geometry.rotations_numba``)
to the local axis-angle rotvec (24, 3) and the hip centre's camera position hip_cam (3,).
``fit_steps`` runs ``torch.optim.Adam``'s update on it (betas 0.9 / 0.999, eps 1e-8, bias
correction; one rate per parameter, the moments carried by the caller). A step costs ~20 µs on this
2-core CPU (the torch graph: ~3 ms). The constants and weights are ``fit_terms``' (``HEAD``,
``TWIST_JOINTS``, ``MIN_DEPTH_M``, ``UNIT_EPS``, ``FitConfig``).

tests/test_video_fit_terms_numba.py holds the value and gradient to torch autograd of ``fit_terms``
(float64) and the update to torch.optim.Adam; tests/test_live.py the fit.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numba
import numpy as np
import torch

from shapecast.body.pose_prior import PRIOR_JOINTS, PosePrior
from shapecast.body.smpl import SMPL_PARENTS
from shapecast.geometry.rotations_numba import (
    forward_kinematics,
    matmul_tn,
    matvec,
    rotmat_to_rotvec,
    rotvec_to_rotmat,
    rotvec_to_rotmat_vjp,
)
from shapecast.video.fit_terms import HEAD, MIN_DEPTH_M, TWIST_JOINTS, UNIT_EPS, FitConfig, FitTargets, FitTerms

__all__ = [
    "Terms",
    "Weights",
    "Targets",
    "History",
    "terms_of",
    "weights_of",
    "targets_of",
    "history_of",
    "body",
    "body_vjp",
    "huber",
    "position_term",
    "reprojection_term",
    "direction_term",
    "depth_order_term",
    "head_term",
    "data_terms",
    "accel_term",
    "rot_velocity_term",
    "root_velocity_term",
    "causal_temporal_terms",
    "limits_term",
    "rest_term",
    "twist_term",
    "pose_prior_term",
    "pose_terms",
    "objective",
    "adam_step",
    "fit_steps",
    "wrap_angles",
    "warm_up",
]

_BETA1, _BETA2, _EPS = 0.9, 0.999, 1e-8  # torch.optim.Adam's defaults


class Terms(NamedTuple):
    """``FitTerms`` and the body's shape as the kernels read them (float64 unless said)."""

    parents: np.ndarray  # (24,) int64, each below its joint (the root's: 0, unused)
    offsets: np.ndarray  # (24, 3) m, each joint from its parent at rest (``smpl_offsets``)
    pos_s: np.ndarray  # (Kp, 24) SMPL joints of each position term (hips widened)
    da_s: np.ndarray  # (Kd, 24) each bone's start
    db_s: np.ndarray  # (Kd, 24) and end
    hv: np.ndarray  # (Kh, 3) unit vectors in the head joint's frame
    lo: np.ndarray  # (24, 3) joint limits (0 where none)
    hi: np.ndarray  # (24, 3)
    finite: np.ndarray  # (24, 3) 1 where limited
    prior_mask: np.ndarray  # (24,) 1 on the joints pulled to rest
    twist: np.ndarray  # (5,) int64 joints whose rotation about y is penalised
    flip: np.ndarray  # (3,) SMPL world axes -> camera axes
    prior_cols: np.ndarray  # (D,) int64 index into rotvec.ravel() of each pose-prior dimension
    prior_whiten: np.ndarray  # (C, D, D) L_c^-1, lower triangular (C = 0: no pose prior)
    prior_means: np.ndarray  # (C, D)
    prior_const: np.ndarray  # (C,) -log w_c + 0.5 log det(2 pi Sigma_c)


class Weights(NamedTuple):
    """``FitConfig``'s weights, the focal length in pixels and the frame rate."""

    position: float
    reprojection: float
    direction: float
    depth_order: float
    accel: float
    rot_velocity: float
    root_velocity: float
    limits: float
    prior: float
    twist: float
    pose_prior: float
    huber_m: float
    f_px: float
    fps: float


class Targets(NamedTuple):
    """One frame's ``FitTargets`` (their frame axis dropped)."""

    pos: np.ndarray  # (Kp, 3) m
    w_pos: np.ndarray  # (Kp,)
    px: np.ndarray  # (Kp, 2) pixels from the image centre
    w_px: np.ndarray  # (Kp,)
    dir: np.ndarray  # (Kd, 3) unit
    w_dir: np.ndarray  # (Kd,)
    sign_dz: np.ndarray  # (Kd,)
    w_dz: np.ndarray  # (Kd,)
    head: np.ndarray  # (Kh, 3) unit
    w_head: np.ndarray  # (Kh,)


class History(NamedTuple):
    """The frames fitted before this one in its segment: count 0, 1 or 2; k1, k0 frames from the
    last to this one and from the one before to the last; rotvec1 (24, 3) and rotmat1 (3, 3) the
    last's pose and root rotation; abs1, abs2 (24, 3) m the last two's absolute joints (unused
    entries zero)."""

    count: int
    k1: float
    k0: float
    rotvec1: np.ndarray
    rotmat1: np.ndarray
    abs1: np.ndarray
    abs2: np.ndarray


def _f64(t) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else t, dtype=np.float64)


@lru_cache(maxsize=4)
def _prior_arrays(path: str) -> tuple[np.ndarray, ...]:
    """``PosePrior.whitened`` of the prior at ``path`` ("": the bundled one): cols, whiten, means, const."""
    return tuple(np.ascontiguousarray(a) for a in PosePrior.load(path or None).whitened())


def terms_of(c: FitTerms, pos_s: torch.Tensor, offsets: torch.Tensor, cfg: FitConfig) -> Terms:
    """``FitTerms`` with the shape's widened ``pos_s`` (K, 24) and ``offsets`` (24, 3) -> ``Terms``."""
    if cfg.w_pose_prior > 0:
        cols, whiten, means, const = _prior_arrays(cfg.pose_prior)
    else:
        d = 3 * len(PRIOR_JOINTS)
        cols, whiten, means, const = np.arange(d, dtype=np.int64), np.zeros((0, d, d)), np.zeros((0, d)), np.zeros(0)
    parents = np.array([max(p, 0) for p in SMPL_PARENTS], np.int64)
    assert (parents[1:] < np.arange(1, len(parents))).all()  # the kernels run the tree in index order
    return Terms(
        parents,
        _f64(offsets),
        _f64(pos_s),
        _f64(c.da_s),
        _f64(c.db_s),
        _f64(c.hv),
        _f64(c.lo),
        _f64(c.hi),
        _f64(c.finite),
        _f64(c.prior_mask[:, 0]),
        np.array(TWIST_JOINTS, np.int64),
        _f64(c.flip),
        cols,
        whiten,
        means,
        const,
    )


def weights_of(cfg: FitConfig, f_px: float, fps: float) -> Weights:
    return Weights(
        float(cfg.w_position),
        float(cfg.w_reprojection),
        float(cfg.w_direction),
        float(cfg.w_depth_order),
        float(cfg.w_accel),
        float(cfg.w_rot_velocity),
        float(cfg.w_root_velocity),
        float(cfg.w_limits),
        float(cfg.w_prior),
        float(cfg.w_twist),
        float(cfg.w_pose_prior),
        float(cfg.huber_m),
        float(f_px),
        float(fps),
    )


def targets_of(tg: FitTargets) -> Targets:
    """One-frame ``FitTargets`` (N = 1) -> ``Targets``."""
    return Targets(*(_f64(getattr(tg, name)[0]) for name in Targets._fields))


def history_of(past: list[tuple[int, np.ndarray, np.ndarray]], frame: int) -> History:
    """past: the (frame, rotvec (24, 3), absolute joints (24, 3)) of up to two frames fitted before
    ``frame``, oldest first -> ``History``."""
    zero = np.zeros((24, 3))
    if not past:
        return History(0, 1.0, 1.0, zero, np.eye(3), zero, zero)
    f1, rv1, abs1 = past[-1]
    rotmat1 = np.empty((3, 3))
    rotvec_to_rotmat(rv1[0], rotmat1)
    f0, _, abs2 = past[-2] if len(past) == 2 else (f1 - 1, None, zero)
    return History(len(past), float(frame - f1), float(f1 - f0), _f64(rv1), rotmat1, _f64(abs1), _f64(abs2))


@numba.njit(cache=True, nogil=True)
def body(rotvec, offsets, parents, local, glob, joints):
    """rotvec (24, 3) local axis-angle -> local, glob (24, 3, 3) local and global rotations and
    joints (24, 3) m hip-centred (``fit_terms.smpl_positions``)."""
    forward_kinematics(rotvec, offsets, parents, local, glob, joints)
    for a in range(3):
        centre = 0.5 * (joints[1, a] + joints[2, a])
        for j in range(rotvec.shape[0]):
            joints[j, a] -= centre


@numba.njit(cache=True, nogil=True)
def huber(err, delta):
    """``fit_terms.huber`` and its derivative."""
    return (0.5 * err * err, err) if err < delta else (delta * (err - 0.5 * delta), delta)


# ---------------------------------------------------------------------------------------------
# The landmark terms (``fit_terms.data_terms``): each of one correspondence k, its value and its
# gradient with respect to its input.
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def position_term(m0, m1, m2, t0, t1, t2, weight, delta):
    """``fit_terms.position_term`` of one matched joint m against its target t (3 floats each) ->
    (value, d value / d m as 3 floats). Scalars in and out: the kernels' loops pass no arrays."""
    d0, d1, d2 = m0 - t0, m1 - t1, m2 - t2
    err = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    h, dh = huber(err, delta)
    if err > 0:
        ge = weight * dh / err
        return weight * h, ge * d0, ge * d1, ge * d2
    return weight * h, 0.0, 0.0, 0.0


@numba.njit(cache=True, nogil=True)
def reprojection_term(c0, c1, c2, u0, v0, weight, f, delta):
    """``fit_terms.reprojection_term`` of one matched joint at c (3 floats) in the camera (c = m flip
    + hip_cam), focal length f px, against its 2D target (u0, v0) px -> (value, d value / d c as 3
    floats)."""
    depth = max(c2, MIN_DEPTH_M)
    u, v = f * c0 / depth - u0, f * c1 / depth - v0
    norm = np.sqrt(u * u + v * v)
    h, dh = huber(norm * depth / f, delta)  # metres at the body's depth, the depth a constant
    if norm > 0:
        s = weight * dh * depth / f / norm  # d value / d (u, v) = s (u, v)
        gc2 = -s * f * (u * c0 + v * c1) / (depth * depth) if c2 >= MIN_DEPTH_M else 0.0
        return weight * h, s * u * f / depth, s * v * f / depth, gc2
    return weight * h, 0.0, 0.0, 0.0


@numba.njit(cache=True, nogil=True)
def direction_term(b0, b1, b2, t0, t1, t2, weight):
    """``fit_terms.direction_term`` of one bone b against its unit target t (3 floats each) ->
    (value, d value / d b as 3 floats)."""
    length = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    clamped = max(length, UNIT_EPS)
    u0, u1, u2 = b0 / clamped, b1 / clamped, b2 / clamped
    d0, d1, d2 = u0 - t0, u1 - t1, u2 - t2
    gu0, gu1, gu2 = 2 * weight * d0, 2 * weight * d1, 2 * weight * d2
    value = weight * (d0 * d0 + d1 * d1 + d2 * d2)
    if length >= UNIT_EPS:
        along = u0 * gu0 + u1 * gu1 + u2 * gu2
        return value, (gu0 - along * u0) / length, (gu1 - along * u1) / length, (gu2 - along * u2) / length
    return value, gu0 / clamped, gu1 / clamped, gu2 / clamped


@numba.njit(cache=True, nogil=True)
def depth_order_term(b2, sign_dz, weight):
    """``fit_terms.depth_order_term`` of one bone's depth b2 against MediaPipe's sign -> (value,
    d value / d b2)."""
    wrong = -b2 * sign_dz  # relu(-dz sign)
    if wrong > 0:
        return weight * wrong * wrong, -(2 * weight * wrong * sign_dz)
    return 0.0, 0.0


@numba.njit(cache=True, nogil=True)
def head_term(glob_head, hv, target, w_head, weight, g_glob_head):
    """``fit_terms.head_term``: the head joint's global rotation glob_head (3, 3) turning its vectors
    hv (Kh, 3) against target (Kh, 3), weights w_head (Kh,) -> its value; adds its gradient with
    respect to glob_head into g_glob_head (3, 3)."""
    hvec = np.empty(3)
    value = 0.0
    for k in range(hv.shape[0]):
        matvec(glob_head, hv[k], hvec)
        wk = weight * w_head[k]
        for a in range(3):
            d = hvec[a] - target[k, a]
            value += wk * d * d
            for b in range(3):
                g_glob_head[a, b] += 2 * wk * d * hv[k, b]
    return value


@numba.njit(cache=True, nogil=True)
def _scatter(rows, minus, k, g0, g1, g2, g_joints):
    """g_joints (24, 3) += rows[k] (- minus[k], unless None) (24,) outer (g0, g1, g2): back through
    a correspondence."""
    for j in range(g_joints.shape[0]):
        s = rows[k, j] if minus is None else rows[k, j] - minus[k, j]
        if s != 0.0:
            g_joints[j, 0] += s * g0
            g_joints[j, 1] += s * g1
            g_joints[j, 2] += s * g2


@numba.njit(cache=True, nogil=True)
def data_terms(joints, glob, hip_cam, terms, w, tg, g_joints, g_glob, grad_hip):
    """``fit_terms.data_terms`` of one frame: joints (24, 3) hip-centred, glob (24, 3, 3), hip_cam
    (3,) -> their sum; adds the gradient into g_joints (24, 3), g_glob (24, 3, 3), grad_hip (3,)."""
    n = joints.shape[0]
    loss = 0.0
    # Position and reprojection of the matched joints pos_s @ joints.
    for k in range(terms.pos_s.shape[0]):
        m0 = m1 = m2 = 0.0
        for j in range(n):
            s = terms.pos_s[k, j]
            m0, m1, m2 = m0 + s * joints[j, 0], m1 + s * joints[j, 1], m2 + s * joints[j, 2]
        value, gm0, gm1, gm2 = position_term(
            m0, m1, m2, tg.pos[k, 0], tg.pos[k, 1], tg.pos[k, 2], w.position * tg.w_pos[k], w.huber_m
        )
        loss += value
        flip = terms.flip
        c0, c1, c2 = m0 * flip[0] + hip_cam[0], m1 * flip[1] + hip_cam[1], m2 * flip[2] + hip_cam[2]
        value, gc0, gc1, gc2 = reprojection_term(
            c0, c1, c2, tg.px[k, 0], tg.px[k, 1], w.reprojection * tg.w_px[k], w.f_px, w.huber_m
        )
        loss += value
        grad_hip[0] += gc0
        grad_hip[1] += gc1
        grad_hip[2] += gc2
        _scatter(terms.pos_s, None, k, gm0 + gc0 * flip[0], gm1 + gc1 * flip[1], gm2 + gc2 * flip[2], g_joints)
    # Direction and depth order of the bones db_s @ joints - da_s @ joints.
    for k in range(terms.da_s.shape[0]):
        b0 = b1 = b2 = 0.0
        for j in range(n):
            s = terms.db_s[k, j] - terms.da_s[k, j]
            b0, b1, b2 = b0 + s * joints[j, 0], b1 + s * joints[j, 1], b2 + s * joints[j, 2]
        value, gb0, gb1, gb2 = direction_term(
            b0, b1, b2, tg.dir[k, 0], tg.dir[k, 1], tg.dir[k, 2], w.direction * tg.w_dir[k]
        )
        loss += value
        value, gz = depth_order_term(b2, tg.sign_dz[k], w.depth_order * tg.w_dz[k])
        loss += value
        _scatter(terms.db_s, terms.da_s, k, gb0, gb1, gb2 + gz, g_joints)
    return loss + head_term(glob[HEAD], terms.hv, tg.head, tg.w_head, w.direction, g_glob[HEAD])


# ---------------------------------------------------------------------------------------------
# The temporal terms against the frames before, which stay fixed (``fit_terms.causal_temporal_terms``)
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def accel_term(joints, hip_cam, flip, hist, w, g_joints, grad_hip):
    """The absolute joints' acceleration (m/s^2) over the last two frames and this one -> its value;
    adds its gradient into g_joints (24, 3) and grad_hip (3,)."""
    n = joints.shape[0]
    value = 0.0
    scale = w.fps * w.fps / ((hist.k1 + hist.k0) / 2)
    for j in range(n):
        for a in range(3):
            x = joints[j, a] + hip_cam[a] * flip[a]
            acc = ((x - hist.abs1[j, a]) / hist.k1 - (hist.abs1[j, a] - hist.abs2[j, a]) / hist.k0) * scale
            value += w.accel / n * acc * acc
            g = 2 * w.accel / n * acc * scale / hist.k1
            g_joints[j, a] += g
            grad_hip[a] += g * flip[a]
    return value


@numba.njit(cache=True, nogil=True)
def _velocity_term(x, x1, k1, weight, grad):
    """weight * the squared change per frame of x (2-D) since x1, k1 frames before -> its value; adds
    its gradient into grad (x's shape)."""
    value = 0.0
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            d = (x[i, a] - x1[i, a]) / k1
            value += weight * d * d
            grad[i, a] += 2 * weight * d / k1
    return value


@numba.njit(cache=True, nogil=True)
def rot_velocity_term(rotvec, hist, w, grad_rotvec):
    """The local rotations' velocity since the last frame -> its value; adds its gradient into grad_rotvec (24, 3)."""
    return _velocity_term(rotvec, hist.rotvec1, hist.k1, w.rot_velocity, grad_rotvec)


@numba.njit(cache=True, nogil=True)
def root_velocity_term(root, hist, w, g_root):
    """The root orientation's change (root (3, 3)) since the last frame -> its value; adds its gradient into
    g_root (3, 3)."""
    return _velocity_term(root, hist.rotmat1, hist.k1, w.root_velocity, g_root)


@numba.njit(cache=True, nogil=True)
def causal_temporal_terms(rotvec, glob, joints, hip_cam, terms, w, hist, g_joints, g_glob, grad_hip, grad_rotvec):
    """``fit_terms.causal_temporal_terms``: their sum; adds their gradients (as each term's)."""
    loss = 0.0
    if hist.count >= 2:
        loss += accel_term(joints, hip_cam, terms.flip, hist, w, g_joints, grad_hip)
    if hist.count >= 1:
        loss += rot_velocity_term(rotvec, hist, w, grad_rotvec)
        loss += root_velocity_term(glob[0], hist, w, g_glob[0])
    return loss


# ---------------------------------------------------------------------------------------------
# Back through the body (``fit_terms.smpl_positions``)
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def body_vjp(rotvec, local, glob, offsets, parents, g_joints, g_glob, grad_rotvec):
    """The gradients g_joints (24, 3) of the hip-centred joints and g_glob (24, 3, 3) of the global
    rotations (both used up) back through the hip centring, the kinematic tree (children before
    parents) and Rodrigues' rotations: added into grad_rotvec (24, 3)."""
    n = rotvec.shape[0]
    for a in range(3):
        total = 0.0
        for j in range(n):
            total += g_joints[j, a]
        g_joints[1, a] -= 0.5 * total
        g_joints[2, a] -= 0.5 * total
    g_local, g_rv = np.empty((3, 3)), np.empty(3)
    for j in range(n - 1, 0, -1):
        p = parents[j]
        # glob[j] = glob[p] local[j], joints[j] = joints[p] + glob[p] offsets[j]
        for a in range(3):
            g_joints[p, a] += g_joints[j, a]
            for b in range(3):
                g_glob[p, a, b] += (
                    g_joints[j, a] * offsets[j, b]
                    + g_glob[j, a, 0] * local[j, b, 0]
                    + g_glob[j, a, 1] * local[j, b, 1]
                    + g_glob[j, a, 2] * local[j, b, 2]
                )
        matmul_tn(glob[p], g_glob[j], g_local)
        rotvec_to_rotmat_vjp(rotvec[j], g_local, g_rv)
        grad_rotvec[j, 0] += g_rv[0]
        grad_rotvec[j, 1] += g_rv[1]
        grad_rotvec[j, 2] += g_rv[2]
    rotvec_to_rotmat_vjp(rotvec[0], g_glob[0], g_rv)
    grad_rotvec[0, 0] += g_rv[0]
    grad_rotvec[0, 1] += g_rv[1]
    grad_rotvec[0, 2] += g_rv[2]


# ---------------------------------------------------------------------------------------------
# The pose terms (``fit_terms.pose_terms``): each adds its gradient into grad_rotvec (24, 3)
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def limits_term(rotvec, terms, weight, grad_rotvec):
    """``fit_terms.limits_term`` -> its value."""
    value = 0.0
    for j in range(rotvec.shape[0]):
        for a in range(3):
            r = rotvec[j, a]
            if terms.finite[j, a] > 0:
                if r < terms.lo[j, a]:
                    value += weight * (terms.lo[j, a] - r) ** 2
                    grad_rotvec[j, a] -= 2 * weight * (terms.lo[j, a] - r)
                elif r > terms.hi[j, a]:
                    value += weight * (r - terms.hi[j, a]) ** 2
                    grad_rotvec[j, a] += 2 * weight * (r - terms.hi[j, a])
    return value


@numba.njit(cache=True, nogil=True)
def rest_term(rotvec, terms, weight, grad_rotvec):
    """``fit_terms.rest_term`` -> its value."""
    value = 0.0
    for j in range(rotvec.shape[0]):
        if terms.prior_mask[j] > 0:
            for a in range(3):
                r = rotvec[j, a]
                value += weight * r * r
                grad_rotvec[j, a] += 2 * weight * r
    return value


@numba.njit(cache=True, nogil=True)
def twist_term(rotvec, terms, weight, grad_rotvec):
    """``fit_terms.twist_term`` -> its value."""
    value = 0.0
    for j in terms.twist:
        value += weight * rotvec[j, 1] ** 2
        grad_rotvec[j, 1] += 2 * weight * rotvec[j, 1]
    return value


@numba.njit(cache=True, nogil=True)
def pose_prior_term(rotvec, terms, weight, grad_rotvec):
    """``fit_terms.pose_prior_term`` as the causal fit poses it: the best component's Mahalanobis
    distance plus its constant -> its value (0 without a prior)."""
    components, dims = terms.prior_const.shape[0], terms.prior_cols.shape[0]
    if components == 0:
        return 0.0
    x, z, z_best = np.empty(dims), np.empty(dims), np.empty(dims)
    flat = rotvec.ravel()
    for d in range(dims):
        x[d] = flat[terms.prior_cols[d]]
    best, best_c = np.inf, 0
    for c in range(components):
        sq = 0.0
        for i in range(dims):
            zi = 0.0
            for j in range(i + 1):
                zi += terms.prior_whiten[c, i, j] * (x[j] - terms.prior_means[c, j])
            z[i] = zi
            sq += zi * zi
        value = 0.5 * sq + terms.prior_const[c]
        if value < best:
            best, best_c = value, c
            z_best[:] = z
    for j in range(dims):
        g = 0.0
        for i in range(j, dims):
            g += terms.prior_whiten[best_c, i, j] * z_best[i]
        col = terms.prior_cols[j]
        grad_rotvec[col // 3, col % 3] += weight * g
    return weight * best


@numba.njit(cache=True, nogil=True)
def pose_terms(rotvec, terms, w, grad_rotvec):
    """``fit_terms.pose_terms``: their sum; adds their gradients into grad_rotvec (24, 3)."""
    loss = limits_term(rotvec, terms, w.limits, grad_rotvec)
    loss += rest_term(rotvec, terms, w.prior, grad_rotvec)
    loss += twist_term(rotvec, terms, w.twist, grad_rotvec)
    return loss + pose_prior_term(rotvec, terms, w.pose_prior, grad_rotvec)


@numba.njit(cache=True, nogil=True)
def objective(rotvec, hip_cam, terms, w, tg, hist, grad_rotvec, grad_hip):
    """The one-frame objective (module doc) at rotvec (24, 3), hip_cam (3,) -> its value; its
    gradient into grad_rotvec (24, 3) and grad_hip (3,)."""
    n = rotvec.shape[0]
    local, glob, joints = np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    body(rotvec, terms.offsets, terms.parents, local, glob, joints)
    g_joints, g_glob = np.zeros((n, 3)), np.zeros((n, 3, 3))
    grad_rotvec[:] = 0.0
    grad_hip[:] = 0.0
    loss = data_terms(joints, glob, hip_cam, terms, w, tg, g_joints, g_glob, grad_hip)
    loss += causal_temporal_terms(
        rotvec, glob, joints, hip_cam, terms, w, hist, g_joints, g_glob, grad_hip, grad_rotvec
    )
    body_vjp(rotvec, local, glob, terms.offsets, terms.parents, g_joints, g_glob, grad_rotvec)
    return loss + pose_terms(rotvec, terms, w, grad_rotvec)


@numba.njit(cache=True, nogil=True)
def adam_step(x, grad, m, v, step, lr):
    """One ``torch.optim.Adam`` step of the parameters x (P,) with their gradient (P,), moments
    m, v (P,) (updated) and the step's number (1 for the first), per-parameter rates lr (P,)."""
    c1, c2 = 1 - _BETA1**step, np.sqrt(1 - _BETA2**step)
    for i in range(x.shape[0]):
        m[i] += (1 - _BETA1) * (grad[i] - m[i])
        v[i] = _BETA2 * v[i] + (1 - _BETA2) * grad[i] * grad[i]
        x[i] -= lr[i] / c1 * m[i] / (np.sqrt(v[i]) / c2 + _EPS)


@numba.njit(cache=True, nogil=True)
def fit_steps(x, m, v, step, steps, lr, terms, w, tg, hist):
    """``steps`` Adam steps on the objective from x (75,) = rotvec (24, 3) then hip_cam (3,) (updated),
    moments m, v (75,), rates lr (75,), after ``step`` steps taken with these moments -> the new step count."""
    grad = np.empty_like(x)
    rotvec, hip_cam = x[:72].reshape(24, 3), x[72:]
    g_rotvec, g_hip = grad[:72].reshape(24, 3), grad[72:]
    for s in range(steps):
        objective(rotvec, hip_cam, terms, w, tg, hist, g_rotvec, g_hip)
        adam_step(x, grad, m, v, step + s + 1, lr)
    return step + steps


@numba.njit(cache=True, nogil=True)
def wrap_angles(rotvec):
    """rotvec (24, 3) in place: a rotation whose angle left [0, pi] as the axis-angle its matrix gives."""
    m = np.empty((3, 3))
    for j in range(rotvec.shape[0]):
        if rotvec[j, 0] ** 2 + rotvec[j, 1] ** 2 + rotvec[j, 2] ** 2 > np.pi**2:
            rotvec_to_rotmat(rotvec[j], m)
            rotmat_to_rotvec(m, rotvec[j])


def warm_up(terms: Terms, w: Weights) -> None:
    """Compile every kernel (or load it from numba's cache) on a dummy frame, so that no frame waits for it."""
    kp, kd, kh = terms.pos_s.shape[0], terms.da_s.shape[0], terms.hv.shape[0]
    tg = Targets(
        np.zeros((kp, 3)),
        np.ones(kp),
        np.zeros((kp, 2)),
        np.ones(kp),
        np.zeros((kd, 3)),
        np.ones(kd),
        np.ones(kd),
        np.ones(kd),
        np.zeros((kh, 3)),
        np.ones(kh),
    )
    x = np.zeros(75)
    x[-1] = 3.0
    fit_steps(x, np.zeros(75), np.zeros(75), 0, 1, np.full(75, 1e-3), terms, w, tg, history_of([], 0))
    out = np.zeros((24, 3))
    body(out, terms.offsets, terms.parents, np.empty((24, 3, 3)), np.empty((24, 3, 3)), np.empty((24, 3)))
    wrap_angles(out)
