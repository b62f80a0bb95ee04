"""The causal fit's one-frame objective, its gradient and its Adam steps as numba kernels in float64
(``video.causal_fit``; a torch autograd graph of the same objective is ~1000 tiny ops a step, whose
dispatch is the whole of its cost).

``objective`` is the objective ``CausalFit`` minimises for one frame: ``video.fit``'s landmark terms
(``data_terms``: position, reprojection with its depth clamp at 0.1 m and its depth scale held
constant, direction, depth order, head), the temporal terms against the two frames fitted before it
(joint acceleration, rotation velocity, the root's turn; per frame of video across skipped frames)
and the pose terms (``pose_terms``: limits, rest pull, twist, the pose prior's best component), with
the same weights, Huber and relu. Its gradient with respect to the local axis-angle rotvec (24, 3)
and the hip centre's camera position hip_cam (3,) is written by hand in reverse mode: through the
terms, the correspondence matrices, the hip centring, SMPL's forward kinematics and Rodrigues'
rotations (``geometry.rotations_numba``). ``fit_steps`` runs ``torch.optim.Adam``'s update on it
(betas 0.9 / 0.999, eps 1e-8, bias correction; one rate per parameter, the moments carried by the
caller). A step costs ~20 µs on this 2-core CPU (the torch graph: ~3 ms).

video.fit's torch terms are the reference: tests/test_fit_kernels.py holds the value and gradient
to torch autograd of them (float64) and the update to torch.optim.Adam; tests/test_live.py the fit.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numba
import numpy as np
import torch

from shapecast.body.pose_prior import PRIOR_JOINTS, PosePrior
from shapecast.body.smpl import SMPL_PARENTS
from shapecast.geometry.rotations_numba import forward_kinematics, matmul_tn, matvec, rotmat_to_rotvec, rotvec_to_rotmat, rotvec_to_rotmat_vjp
from shapecast.video.fit import _TWIST_JOINTS, HEAD, FitConfig, FitTargets, FitTerms

__all__ = ["Terms", "Weights", "Targets", "History", "terms_of", "weights_of", "targets_of", "history_of", "body", "objective", "adam_step", "fit_steps", "wrap_angles", "warm_up"]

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
        parents, _f64(offsets), _f64(pos_s), _f64(c.da_s), _f64(c.db_s), _f64(c.hv), _f64(c.lo), _f64(c.hi), _f64(c.finite),
        _f64(c.prior_mask[:, 0]), np.array(_TWIST_JOINTS, np.int64), _f64(c.flip), cols, whiten, means, const,
    )  # fmt: skip


def weights_of(cfg: FitConfig, f_px: float, fps: float) -> Weights:
    return Weights(
        float(cfg.w_position), float(cfg.w_reprojection), float(cfg.w_direction), float(cfg.w_depth_order), float(cfg.w_accel),
        float(cfg.w_rot_velocity), float(cfg.w_root_velocity), float(cfg.w_limits), float(cfg.w_prior), float(cfg.w_twist),
        float(cfg.w_pose_prior), float(cfg.huber_m), float(f_px), float(fps),
    )  # fmt: skip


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
    joints (24, 3) m hip-centred (``video.fit._smpl_positions``)."""
    forward_kinematics(rotvec, offsets, parents, local, glob, joints)
    for a in range(3):
        centre = 0.5 * (joints[1, a] + joints[2, a])
        for j in range(rotvec.shape[0]):
            joints[j, a] -= centre


@numba.njit(cache=True, nogil=True)
def _huber(err, delta):
    """``video.fit._huber`` and its derivative."""
    return (0.5 * err * err, err) if err < delta else (delta * (err - 0.5 * delta), delta)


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
    flip, f, delta = terms.flip, w.f_px, w.huber_m
    loss = 0.0

    # Position and reprojection of the matched joints pos_s @ joints.
    for k in range(terms.pos_s.shape[0]):
        m0 = m1 = m2 = 0.0
        for j in range(n):
            s = terms.pos_s[k, j]
            m0, m1, m2 = m0 + s * joints[j, 0], m1 + s * joints[j, 1], m2 + s * joints[j, 2]
        gm0 = gm1 = gm2 = 0.0
        d0, d1, d2 = m0 - tg.pos[k, 0], m1 - tg.pos[k, 1], m2 - tg.pos[k, 2]
        err = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        wk = w.position * tg.w_pos[k]
        h, dh = _huber(err, delta)
        loss += wk * h
        if err > 0:
            ge = wk * dh / err
            gm0, gm1, gm2 = ge * d0, ge * d1, ge * d2
        c0, c1, c2 = m0 * flip[0] + hip_cam[0], m1 * flip[1] + hip_cam[1], m2 * flip[2] + hip_cam[2]
        depth = max(c2, 0.1)
        u, v = f * c0 / depth - tg.px[k, 0], f * c1 / depth - tg.px[k, 1]
        norm = np.sqrt(u * u + v * v)
        wk = w.reprojection * tg.w_px[k]
        h, dh = _huber(norm * depth / f, delta)  # metres at the body's depth, the depth a constant
        loss += wk * h
        if norm > 0:
            s = wk * dh * depth / f / norm  # d loss / d (u, v) = s (u, v)
            gc0, gc1 = s * u * f / depth, s * v * f / depth
            gc2 = -s * f * (u * c0 + v * c1) / (depth * depth) if c2 >= 0.1 else 0.0
            grad_hip[0] += gc0
            grad_hip[1] += gc1
            grad_hip[2] += gc2
            gm0, gm1, gm2 = gm0 + gc0 * flip[0], gm1 + gc1 * flip[1], gm2 + gc2 * flip[2]
        for j in range(n):
            s = terms.pos_s[k, j]
            if s != 0.0:
                g_joints[j, 0] += s * gm0
                g_joints[j, 1] += s * gm1
                g_joints[j, 2] += s * gm2

    # Bone directions and the depth order of bones db_s @ joints - da_s @ joints.
    for k in range(terms.da_s.shape[0]):
        b0 = b1 = b2 = 0.0
        for j in range(n):
            s = terms.db_s[k, j] - terms.da_s[k, j]
            b0, b1, b2 = b0 + s * joints[j, 0], b1 + s * joints[j, 1], b2 + s * joints[j, 2]
        length = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        clamped = max(length, 1e-6)  # video.fit._unit
        u0, u1, u2 = b0 / clamped, b1 / clamped, b2 / clamped
        d0, d1, d2 = u0 - tg.dir[k, 0], u1 - tg.dir[k, 1], u2 - tg.dir[k, 2]
        wk = w.direction * tg.w_dir[k]
        loss += wk * (d0 * d0 + d1 * d1 + d2 * d2)
        gu0, gu1, gu2 = 2 * wk * d0, 2 * wk * d1, 2 * wk * d2
        if length >= 1e-6:
            along = u0 * gu0 + u1 * gu1 + u2 * gu2
            gb0, gb1, gb2 = (gu0 - along * u0) / length, (gu1 - along * u1) / length, (gu2 - along * u2) / length
        else:
            gb0, gb1, gb2 = gu0 / clamped, gu1 / clamped, gu2 / clamped
        wrong = -b2 * tg.sign_dz[k]  # relu(-dz sign)
        if wrong > 0:
            wk = w.depth_order * tg.w_dz[k]
            loss += wk * wrong * wrong
            gb2 -= 2 * wk * wrong * tg.sign_dz[k]
        for j in range(n):
            s = terms.db_s[k, j] - terms.da_s[k, j]
            if s != 0.0:
                g_joints[j, 0] += s * gb0
                g_joints[j, 1] += s * gb1
                g_joints[j, 2] += s * gb2

    # The head joint's frame: its vectors hv against the ear axis and nose direction.
    hvec = np.empty(3)
    for k in range(terms.hv.shape[0]):
        matvec(glob[HEAD], terms.hv[k], hvec)
        wk = w.direction * tg.w_head[k]
        for a in range(3):
            d = hvec[a] - tg.head[k, a]
            loss += wk * d * d
            for b in range(3):
                g_glob[HEAD, a, b] += 2 * wk * d * terms.hv[k, b]

    # Temporal terms against the frames before (fixed).
    if hist.count >= 2:
        scale = w.fps * w.fps / ((hist.k1 + hist.k0) / 2)
        for j in range(n):
            for a in range(3):
                x = joints[j, a] + hip_cam[a] * flip[a]
                acc = ((x - hist.abs1[j, a]) / hist.k1 - (hist.abs1[j, a] - hist.abs2[j, a]) / hist.k0) * scale
                loss += w.accel / n * acc * acc
                g = 2 * w.accel / n * acc * scale / hist.k1
                g_joints[j, a] += g
                grad_hip[a] += g * flip[a]
    if hist.count >= 1:
        for j in range(n):
            for a in range(3):
                d = (rotvec[j, a] - hist.rotvec1[j, a]) / hist.k1
                loss += w.rot_velocity * d * d
                grad_rotvec[j, a] += 2 * w.rot_velocity * d / hist.k1
        for a in range(3):
            for b in range(3):
                d = (glob[0, a, b] - hist.rotmat1[a, b]) / hist.k1
                loss += w.root_velocity * d * d
                g_glob[0, a, b] += 2 * w.root_velocity * d / hist.k1

    # Back through the hip centring and the kinematic tree (children before parents).
    for a in range(3):
        total = 0.0
        for j in range(n):
            total += g_joints[j, a]
        g_joints[1, a] -= 0.5 * total
        g_joints[2, a] -= 0.5 * total
    g_local, g_rv = np.empty((3, 3)), np.empty(3)
    for j in range(n - 1, 0, -1):
        p = terms.parents[j]
        # glob[j] = glob[p] local[j], joints[j] = joints[p] + glob[p] offsets[j]
        for a in range(3):
            g_joints[p, a] += g_joints[j, a]
            for b in range(3):
                g_glob[p, a, b] += g_joints[j, a] * terms.offsets[j, b] + g_glob[j, a, 0] * local[j, b, 0] + g_glob[j, a, 1] * local[j, b, 1] + g_glob[j, a, 2] * local[j, b, 2]
        matmul_tn(glob[p], g_glob[j], g_local)
        rotvec_to_rotmat_vjp(rotvec[j], g_local, g_rv)
        grad_rotvec[j, 0] += g_rv[0]
        grad_rotvec[j, 1] += g_rv[1]
        grad_rotvec[j, 2] += g_rv[2]
    rotvec_to_rotmat_vjp(rotvec[0], g_glob[0], g_rv)
    grad_rotvec[0, 0] += g_rv[0]
    grad_rotvec[0, 1] += g_rv[1]
    grad_rotvec[0, 2] += g_rv[2]

    # Pose terms: limits, rest pull, twist.
    for j in range(n):
        for a in range(3):
            r = rotvec[j, a]
            if terms.finite[j, a] > 0:
                if r < terms.lo[j, a]:
                    loss += w.limits * (terms.lo[j, a] - r) ** 2
                    grad_rotvec[j, a] -= 2 * w.limits * (terms.lo[j, a] - r)
                elif r > terms.hi[j, a]:
                    loss += w.limits * (r - terms.hi[j, a]) ** 2
                    grad_rotvec[j, a] += 2 * w.limits * (r - terms.hi[j, a])
            if terms.prior_mask[j] > 0:
                loss += w.prior * r * r
                grad_rotvec[j, a] += 2 * w.prior * r
    for j in terms.twist:
        loss += w.twist * rotvec[j, 1] ** 2
        grad_rotvec[j, 1] += 2 * w.twist * rotvec[j, 1]

    # The pose prior: its best component's Mahalanobis distance.
    components, dims = terms.prior_const.shape[0], terms.prior_cols.shape[0]
    if components > 0:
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
        loss += w.pose_prior * best
        for j in range(dims):
            g = 0.0
            for i in range(j, dims):
                g += terms.prior_whiten[best_c, i, j] * z_best[i]
            col = terms.prior_cols[j]
            grad_rotvec[col // 3, col % 3] += w.pose_prior * g
    return loss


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
    tg = Targets(np.zeros((kp, 3)), np.ones(kp), np.zeros((kp, 2)), np.ones(kp), np.zeros((kd, 3)), np.ones(kd), np.ones(kd), np.ones(kd), np.zeros((kh, 3)), np.ones(kh))
    x = np.zeros(75)
    x[-1] = 3.0
    fit_steps(x, np.zeros(75), np.zeros(75), 0, 1, np.full(75, 1e-3), terms, w, tg, history_of([], 0))
    out = np.zeros((24, 3))
    body(out, terms.offsets, terms.parents, np.empty((24, 3, 3)), np.empty((24, 3, 3)), np.empty((24, 3)))
    wrap_angles(out)
