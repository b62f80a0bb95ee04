"""The compiled twin of ``forecast.steps`` (numba, float64): the steps of ``ForecastSteps`` for the
``Forecaster``'s smpl72 windows of a model trained on canonical SMPL poses (the bundled ones), on
the CPU. Its references: ``forecast/steps.py`` (``observe``, ``range_weight``, ``finish``; the
constants ``RANGE_NLL_THRESHOLD``, ``RANGE_NLL_RAMP``), ``retarget/canonical.py:canonical_globals``
of SMPL's own skeleton (the canonical poses; ``HINGE_*``, ``LIMBS``) and ``body/pose_prior.py``
(``PosePrior.nll``, the range check). Bound by tests/test_forecast_steps_numba.py (each kernel
against its torch step) and tests/test_live.py (the whole fast path against ``Predictor.predict``).

The same steps as explicit loops over frames and joints: a few kernel calls per forecast instead of
some thousand torch (or a hundred numpy) ones. Each model-rate frame's share of the canonical poses
(its FK, trunk, collars, feet, bone directions, hinge-axis terms) and of the range check's
pose-prior nll is made once, by one kernel call, into a ring buffer of terms beside the frames; a
forecast is one kernel for the window's canonical poses and network input (the hinge axes summed
over the window, the limbs finished, yaw), one for the range check, the network, and one for the
rest (yaw back, onto the input's own form, held columns). Same numbers to float rounding (~1e-6
rad). The kernels are compiled when a ``WindowForecast`` is made, or loaded from numba's cache
(``cache=True``: ``__pycache__`` beside this file, or where that is read-only numba's user-wide
cache, ``NUMBA_CACHE_DIR`` if set).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numba
import numpy as np

from shapecast.body.pose_prior import PRIOR_JOINTS, PosePrior
from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS, smpl_skeleton
from shapecast.forecast.steps import RANGE_NLL_RAMP, RANGE_NLL_THRESHOLD, RangeCheck
from shapecast.geometry.rotations_numba import (
    cross,
    forward_kinematics,
    matmul,
    matmul_tn,
    matvec,
    matvec_tn,
    rotmat_to_rotvec,
    rotvec_to_rotmat,
    shortest_arc,
    unit,
)
from shapecast.retarget.canonical import HINGE_MIN_BEND_DEG, HINGE_MIN_WEIGHT, HINGE_REST_AXES, LIMBS

__all__ = ["WindowForecast"]

_TRUNK = (0, 3, 6, 9, 12, 15, 13, 14)  # pelvis, spine1-3, neck, head, collars: no hinge in their locals
_TRUNK_PARENT_SLOT = tuple(
    _TRUNK.index(max(SMPL_PARENTS[j], 0)) for j in _TRUNK
)  # each one's parent, as its index in _TRUNK
# One model-rate frame's terms, one row of WindowForecast.terms: the offset of each, then the width.
# _G (24, 3, 3) source globals, _C (8, 3, 3) canonical globals of _TRUNK, _TR (8, 3) their canonical
# locals (axis-angle), per limb (LIMBS) _UA, _UB (4, 3) unit upper and lower bones, _W (4,) hinge
# weight sin^2(bend) (0 where straight), _WL (4, 3) its weighted hinge axis in the upper segment's
# frame, _FEET (2, 3, 3) the feet's globals, _HAND (2, 3) the wrist -> hand bones.
_G, _C, _TR, _UA, _UB, _W, _WL, _FEET, _HAND, _K = 0, 216, 288, 312, 324, 336, 340, 352, 370, 376


class _Rig(NamedTuple):
    """SMPL's skeleton and the canonical form's constants, as the kernels read them."""

    parents: np.ndarray  # (24,) int64 parent joint (the root's: 0, unused)
    offsets: np.ndarray  # (24, 3) m, each joint from its parent at rest
    limbs: np.ndarray  # (4, 4) int64 upper, middle, end, distal joint of each limb (LIMBS)
    limb_parent_slot: np.ndarray  # (4,) int64 the upper joint's parent, as its index in _TRUNK
    n0: np.ndarray  # (4, 3) rest hinge axes (also the fallback: SMPL is the source rig)
    f0_upper_t: np.ndarray  # (4, 3, 3) rest frames of the upper bones, transposed
    f0_middle_t: np.ndarray  # (4, 3, 3) of the lower bones
    f0_feet_t: np.ndarray  # (2, 3, 3) of the feet
    rest_distal: np.ndarray  # (4, 3) m, end -> distal joint at rest
    rest_collar: np.ndarray  # (2, 3) m, collar -> shoulder at rest
    min_sin: float  # sin(HINGE_MIN_BEND_DEG)
    min_weight: float  # HINGE_MIN_WEIGHT


@lru_cache(maxsize=1)
def _smpl_rig() -> _Rig:
    skeleton = smpl_skeleton()
    rest = np.asarray(skeleton.rest_positions_m(), np.float64)
    limbs = np.array(LIMBS, np.int64)
    up, mid, end, dist = limbs.T
    n0 = np.array([HINGE_REST_AXES[SMPL_JOINT_NAMES[j]] for j in up], np.float64)
    rest_distal = rest[dist] - rest[end]
    feet = limbs[0::2]  # LIMBS: left leg, left arm, right leg, right arm
    f0_feet = _frames_of(rest[feet[:, 3]] - rest[feet[:, 2]], rest[feet[:, 1]] - rest[feet[:, 2]])
    return _Rig(
        np.array([max(q, 0) for q in SMPL_PARENTS], np.int64),
        np.asarray(skeleton.offsets_m, np.float64),
        limbs,
        np.array([_TRUNK.index(SMPL_PARENTS[j]) for j in up], np.int64),
        n0,
        _frames_of(rest[mid] - rest[up], n0).transpose(0, 2, 1).copy(),
        _frames_of(rest[end] - rest[mid], n0).transpose(0, 2, 1).copy(),
        f0_feet.transpose(0, 2, 1).copy(),
        rest_distal,
        rest[[16, 17]] - rest[[13, 14]],
        float(np.sin(np.deg2rad(HINGE_MIN_BEND_DEG))),
        float(HINGE_MIN_WEIGHT),
    )


def _frames_of(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """(N, 3) each -> (N, 3, 3) ``_frame`` of each unit primary and secondary."""
    out = np.empty((len(primary), 3, 3))
    for i in range(len(primary)):
        x = np.empty(3)
        unit(primary[i], x)
        _frame(x, secondary[i], out[i])
    return out


class _Prior(NamedTuple):
    """The bundled pose prior (``Predictor``'s range check) as the kernels read it, its dimensions
    reordered: first the ``fixed`` ones, whose canonical values a frame has on its own (the trunk's
    locals, the leaves' rest), then those that depend on the window's hinge axes (the limbs'). With
    the Cholesky factor L_k of the reordered covariance, z = L_k^-1 (x - mu_k) is lower triangular in
    x: its first ``fixed`` entries and the fixed columns' share of the others are made once per frame
    (``_frame_terms``), the rest per window (``_median_nll``). Same nll: a reordering changes neither
    the Mahalanobis distance nor the determinant."""

    cols: np.ndarray  # (D,) int64 the column of a (72,) pose of each dimension
    fixed: int
    whiten: np.ndarray  # (K, D, D) L_k^-1 (lower triangular)
    shift: np.ndarray  # (K, D) L_k^-1 mu_k
    const: np.ndarray  # (K,) -log w_k + 0.5 log det(2 pi Sigma_k) (``PosePrior.nll_function``)


@lru_cache(maxsize=1)
def _bundled_prior() -> _Prior:
    prior = PosePrior.load()
    fixed = np.isin(np.array(PRIOR_JOINTS).repeat(3), [*_TRUNK, *(limb[3] for limb in LIMBS)])
    cols, whiten, means, const = prior.whitened(np.concatenate([np.flatnonzero(fixed), np.flatnonzero(~fixed)]))
    return _Prior(cols, int(fixed.sum()), whiten, np.einsum("kij,kj->ki", whiten, means), const)


class WindowForecast:
    """The fast forecast of smpl72 windows for a predictor trained on canonical SMPL poses: per-frame
    terms (``add``, each model-rate frame once) kept in a ring buffer like the Forecaster's, and the
    forecast of the last T of them (``__call__``). Its kernels are compiled (or loaded from numba's
    cache) when it is made, not at the first forecast."""

    def __init__(self, predictor, capacity: int, network):
        self.p, self.capacity, self.network = predictor, capacity, network
        self.mean, self.std = (
            v.cpu().numpy().astype(np.float64) for v in (predictor.mean, predictor.std)
        )  # (72,) each
        self.rig = _smpl_rig()
        self.prior = _bundled_prior()
        self.hold = np.array(predictor.hold_dims, np.int64)
        self.free = np.array(
            [j for j in range(24) if not {3 * j, 3 * j + 1, 3 * j + 2} <= set(predictor.hold_dims)], np.int64
        )
        # Each frame's terms at f % capacity and again capacity later; the pose prior's share apart (_Prior).
        self.terms = np.zeros((2 * capacity, _K))
        k, d = self.prior.shift.shape
        self.prior_terms = np.zeros((2 * capacity, k, 1 + d - self.prior.fixed))
        past = predictor.past_frames
        self.canon, self.norm, self.last = np.empty((past, 72)), np.empty((past, 72), np.float32), np.empty((24, 3, 3))
        # Compile the kernels (or load them from numba's cache) now, not at the first forecast: on a rest pose.
        rest = np.zeros((1, 75), np.float32)  # poses, trans
        self.add(rest, 0)
        yaw = _observe(
            self.terms[:1],
            self.rig,
            predictor.canonical_yaw,
            self.mean,
            self.std,
            self.canon[:1],
            self.norm[:1],
            self.last,
        )
        _median_nll(self.canon[:1], self.prior_terms[:1], self.prior)
        _finish(
            self.norm[:1],
            self.mean,
            self.std,
            yaw,
            predictor.canonical_yaw,
            self.last,
            self.terms[0],
            self.rig,
            self.free,
            self.hold,
            rest[0],
            np.empty((1, 72), np.float32),
        )
        self.done = 0  # model-rate frames of the segment whose terms are in

    def add(self, rows: np.ndarray, first: int) -> None:
        """rows (n, >= 72) float32: model-rate frames first, first + 1, ... of the segment -> their terms."""
        _frame_terms(rows, first, self.terms, self.prior_terms, self.rig, self.prior)
        self.done = first + len(rows)

    def __call__(self, rows: np.ndarray, count: int, frames: int, action) -> np.ndarray | None:
        """rows (T, >= 72) float32 the window's raw frames, the last of the segment's ``count`` (fewer
        than T: padded in front with its first frame) -> (frames, 72) float32 raw forecast, or None
        where the range check flags the window (the exact path blends it)."""
        p, n = self.p, len(rows)
        if count >= n:
            start = (count - n) % self.capacity
            terms, prior_terms = self.terms[start : start + n], self.prior_terms[start : start + n]
        else:  # the segment's frames are in slots 0 .. count - 1; a padded frame's terms are its first's
            pad = np.zeros(n, np.int64)
            pad[n - count :] = np.arange(count)
            terms, prior_terms = self.terms[pad], self.prior_terms[pad]
        yaw = _observe(terms, self.rig, p.canonical_yaw, self.mean, self.std, self.canon[:n], self.norm[:n], self.last)
        if p.range_check:
            nll = _median_nll(self.canon[:n], prior_terms, self.prior)
            weight = min(max((nll - RANGE_NLL_THRESHOLD) / RANGE_NLL_RAMP, 0.0), 1.0)
            p.last_range_check = RangeCheck(
                np.array([nll], np.float32), np.array([weight], np.float32), fallback=p.steps.fallback_name
            )
            if p.last_range_check.flagged.any():
                return None
        pred = np.ascontiguousarray(self.network(self.norm[:n], frames, action), np.float32)
        out = np.empty((frames, 72), np.float32)
        _finish(
            pred,
            self.mean,
            self.std,
            yaw,
            p.canonical_yaw,
            self.last,
            terms[n - 1],
            self.rig,
            self.free,
            self.hold,
            rows[-1],
            out,
        )
        return out


@numba.njit(cache=True, nogil=True)
def _frame(x, s, out):
    """(3,) unit primary x, secondary s -> out (3, 3) columns (x, s made orthogonal to x, their cross)."""
    x0, x1, x2 = x[0], x[1], x[2]
    d = s[0] * x0 + s[1] * x1 + s[2] * x2
    y0, y1, y2 = s[0] - d * x0, s[1] - d * x1, s[2] - d * x2
    n = max(np.sqrt(y0 * y0 + y1 * y1 + y2 * y2), 1e-9)
    y0, y1, y2 = y0 / n, y1 / n, y2 / n
    out[0, 0], out[1, 0], out[2, 0] = x0, x1, x2
    out[0, 1], out[1, 1], out[2, 1] = y0, y1, y2
    out[0, 2], out[1, 2], out[2, 2] = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0


@numba.njit(cache=True, nogil=True)
def _fraction(m, divisor, rv, out):
    """(3, 3) -> out (3, 3) the same rotation about the same axis by 1 / divisor of its angle (rv: (3,) scratch)."""
    rotmat_to_rotvec(m, rv)
    for k in range(3):
        rv[k] /= divisor
    rotvec_to_rotmat(rv, out)


@numba.njit(cache=True, nogil=True)
def _frame_terms(rows, first, terms, prior_terms, rig, prior):
    """rows (n, >= 72) float32: SMPL poses of model-rate frames first, first + 1, ... -> their terms
    into rows f % capacity and f % capacity + capacity of terms (2 * capacity, _K), and the pose
    prior's share (``_prior_share``) likewise into prior_terms (2 * capacity, K, 1 + D - prior.fixed)."""
    cap = terms.shape[0] // 2
    local, pos, pose, rotvec = np.empty((24, 3, 3)), np.empty((24, 3)), np.zeros(72), np.empty((24, 3))
    rv, v, v2, tmp, step = np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    for i in range(rows.shape[0]):
        slot = (first + i) % cap
        row = terms[slot]
        g, c, tr = row[_G:_C].reshape((24, 3, 3)), row[_C:_TR].reshape((8, 3, 3)), row[_TR:_UA].reshape((8, 3))
        ua, ub, w, wl = (
            row[_UA:_UB].reshape((4, 3)),
            row[_UB:_W].reshape((4, 3)),
            row[_W:_WL],
            row[_WL:_FEET].reshape((4, 3)),
        )
        feet, hand = row[_FEET:_HAND].reshape((2, 3, 3)), row[_HAND:_K].reshape((2, 3))
        for j in range(24):  # float64 before any arithmetic
            for k in range(3):
                rotvec[j, k] = rows[i, 3 * j + k]
        forward_kinematics(rotvec, rig.offsets, rig.parents, local, g, pos)
        # Trunk (canonical_globals): the pelvis -> chest and chest -> head turns shared evenly.
        c[0] = g[0]
        matmul_tn(g[0], g[9], tmp)
        _fraction(tmp, 3.0, rv, step)
        for s in range(1, 4):
            matmul(c[s - 1], step, c[s])
        matmul_tn(c[3], g[15], tmp)
        _fraction(tmp, 2.0, rv, step)
        for s in range(4, 6):
            matmul(c[s - 1], step, c[s])
        for s in range(
            2
        ):  # collars (joints 13, 14): the rest bone to the shoulder turned onto the frame's, in the chest's frame
            for k in range(3):
                v[k] = pos[16 + s, k] - pos[13 + s, k]
            matvec_tn(c[3], v, v2)
            shortest_arc(rig.rest_collar[s], v2, tmp)
            matmul(c[3], tmp, c[6 + s])
        rotmat_to_rotvec(c[0], tr[0])  # the root's local is its global
        for s in range(1, 8):
            matmul_tn(c[_TRUNK_PARENT_SLOT[s]], c[s], tmp)
            rotmat_to_rotvec(tmp, tr[s])
        # Limbs: bone directions and the hinge's evidence (hinge_axis); feet and hands.
        for m in range(4):
            up, mid, end, dist = rig.limbs[m, 0], rig.limbs[m, 1], rig.limbs[m, 2], rig.limbs[m, 3]
            for k in range(3):
                v[k] = pos[mid, k] - pos[up, k]
                v2[k] = pos[end, k] - pos[mid, k]
            unit(v, ua[m])
            unit(v2, ub[m])
            cross(ua[m], ub[m], v)
            sin = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            w[m] = sin * sin if sin > rig.min_sin else 0.0
            unit(v, v)
            matvec_tn(g[up], v, wl[m])
            for k in range(3):
                wl[m, k] *= w[m]
            if m % 2 == 0:  # legs: the foot from ankle -> toe, the shin in its sagittal plane
                for k in range(3):
                    v[k] = pos[dist, k] - pos[end, k]
                    v2[k] = pos[mid, k] - pos[end, k]
                unit(v, v)
                _frame(v, v2, tmp)
                matmul(tmp, rig.f0_feet_t[m // 2], feet[m // 2])
            else:  # arms: the wrist -> hand bone
                for k in range(3):
                    hand[m // 2, k] = pos[dist, k] - pos[end, k]
        terms[slot + cap] = row
        for s in range(8):  # the canonical pose's fixed columns: the trunk's, and the leaves' (rest, 0)
            for k in range(3):
                pose[3 * _TRUNK[s] + k] = tr[s, k]
        _prior_share(pose, prior, prior_terms[slot])
        prior_terms[slot + cap] = prior_terms[slot]


@numba.njit(cache=True, nogil=True)
def _prior_share(pose, prior, part):
    """pose (72,) a canonical pose whose fixed columns (``_Prior``) are set -> part (K, 1 + D - fixed):
    per component the squares of z's fixed entries summed, then the fixed columns' share of its others."""
    fixed = prior.fixed
    x = np.empty(fixed)
    for d in range(fixed):
        x[d] = pose[prior.cols[d]]
    for comp in range(part.shape[0]):
        sq = 0.0
        for i in range(prior.cols.shape[0]):
            z = -prior.shift[comp, i]
            for j in range(min(i + 1, fixed)):
                z += prior.whiten[comp, i, j] * x[j]
            if i < fixed:
                sq += z * z
            else:
                part[comp, 1 + i - fixed] = z
        part[comp, 0] = sq


@numba.njit(cache=True, nogil=True)
def _observe(terms, rig, canonical_yaw, mean, std, canon, norm, last):
    """The window's terms (T, _K), oldest first -> canon (T, 72) its canonical poses, norm
    (T, 72) float32 the network's input (turned to heading 0 at the last frame with canonical_yaw,
    normalised by mean, std (72,)), last (24, 3, 3) the canonical globals of its last frame; returns
    the yaw (radians; 0 without canonical_yaw)."""
    n = canon.shape[0]
    axis, v = np.empty((4, 3)), np.empty(3)
    for m in range(4):  # hinge_axis over the window: its bent frames' axes, weighted
        total = 0.0
        v[:] = 0.0
        for t in range(n):
            total += terms[t, _W + m]
            for k in range(3):
                v[k] += terms[t, _WL + 3 * m + k]
        if total >= rig.min_weight:
            unit(v, axis[m])
        else:
            axis[m] = rig.n0[m]
    normal, tmp, upper, middle, end_g = (
        np.empty(3),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
    )
    for t in range(n):
        row = terms[t]
        g, c, tr = row[_G:_C].reshape((24, 3, 3)), row[_C:_TR].reshape((8, 3, 3)), row[_TR:_UA].reshape((8, 3))
        ua, ub = row[_UA:_UB].reshape((4, 3)), row[_UB:_W].reshape((4, 3))
        feet, hand = row[_FEET:_HAND].reshape((2, 3, 3)), row[_HAND:_K].reshape((2, 3))
        pose = canon[t].reshape((24, 3))
        for s in range(8):
            pose[_TRUNK[s]] = tr[s]
        for m in range(4):
            up, mid, end, dist = rig.limbs[m, 0], rig.limbs[m, 1], rig.limbs[m, 2], rig.limbs[m, 3]
            matvec(g[up], axis[m], normal)
            _frame(ua[m], normal, tmp)
            matmul(tmp, rig.f0_upper_t[m], upper)
            _frame(ub[m], normal, tmp)
            matmul(tmp, rig.f0_middle_t[m], middle)
            if m % 2 == 0:
                end_g[:] = feet[m // 2]
            else:  # the forearm's rest wrist -> hand bone turned onto the frame's, no twist
                matvec(middle, rig.rest_distal[m], v)
                shortest_arc(v, hand[m // 2], tmp)
                matmul(tmp, middle, end_g)
            matmul_tn(c[rig.limb_parent_slot[m]], upper, tmp)
            rotmat_to_rotvec(tmp, pose[up])
            matmul_tn(upper, middle, tmp)
            rotmat_to_rotvec(tmp, pose[mid])
            matmul_tn(middle, end_g, tmp)
            rotmat_to_rotvec(tmp, pose[end])
            pose[dist] = 0.0  # the leaf keeps its parent's global: rest
            if t == n - 1:
                last[up] = upper
                last[mid] = middle
                last[end] = end_g
                last[dist] = end_g
        if t == n - 1:
            for s in range(8):
                last[_TRUNK[s]] = c[s]
    yaw = 0.0
    for t in range(n):
        for d in range(72):
            norm[t, d] = (canon[t, d] - mean[d]) / std[d]
    if canonical_yaw:  # the root's canonical global is its source global
        root = terms[n - 1, _C : _C + 9].reshape((3, 3))
        yaw = np.arctan2(root[0, 2], root[2, 2])
        turn = _yaw(-yaw)
        for t in range(n):
            matmul(turn, terms[t, _C : _C + 9].reshape((3, 3)), tmp)
            rotmat_to_rotvec(tmp, v)
            for k in range(3):
                norm[t, k] = (v[k] - mean[k]) / std[k]
    return yaw


@numba.njit(cache=True, nogil=True)
def _yaw(angle):
    """(3, 3) the turn by ``angle`` radians about +Y."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((3, 3))
    out[0, 0], out[0, 2], out[1, 1], out[2, 0], out[2, 2] = c, s, 1.0, -s, c
    return out


@numba.njit(cache=True, nogil=True)
def _median_nll(canon, prior_terms, prior):
    """canon (T, 72) the window's canonical poses, prior_terms its frames' (T, K, ...) -> the
    median over its frames (the lower middle value, as torch's) of the max-mixture nll (nats) under
    the pose prior (``_Prior``; ``PosePrior.nll``)."""
    n, fixed, dims = canon.shape[0], prior.fixed, prior.cols.shape[0]
    x = np.empty((dims - fixed, n))  # frames innermost: each weight times a vector of frames
    for i in range(fixed, dims):
        for t in range(n):
            x[i - fixed, t] = canon[t, prior.cols[i]]
    z, sq, best = np.empty(n), np.empty(n), np.full(n, np.inf)
    for comp in range(prior_terms.shape[1]):
        for t in range(n):
            sq[t] = prior_terms[t, comp, 0]
        for i in range(fixed, dims):  # z_i = (L^-1 x)_i - (L^-1 mu)_i: the fixed columns' share, then the window's
            for t in range(n):
                z[t] = prior_terms[t, comp, 1 + i - fixed]
            for j in range(fixed, i + 1):
                w = prior.whiten[comp, i, j]
                for t in range(n):
                    z[t] += w * x[j - fixed, t]
            for t in range(n):
                sq[t] += z[t] * z[t]
        for t in range(n):
            best[t] = min(best[t], 0.5 * sq[t] + prior.const[comp])
    return np.sort(best)[(n - 1) // 2]


@numba.njit(cache=True, nogil=True)
def _finish(pred, mean, std, yaw, canonical_yaw, last, terms_row, rig, free, hold, held, out):
    """pred (F, 72) float32 the network's normalised output -> out (F, 72) float32 raw: denormalised,
    turned back by yaw, put onto the input's own form (the joints free, those with a column not held),
    the columns hold copied from held (>= 72,) the last raw frame. The input's form
    (steps._onto_input_form): each joint's global G_j times O_j = C_j^T S_j, C and S the canonical
    (last (24, 3, 3)) and source (in terms_row (_K,)) globals of the last frame; its local
    (G_p O_p)^T G_j O_j = O_p^T L_j O_j needs no FK."""
    offset = np.empty((24, 3, 3))
    source = terms_row[_G:_C].reshape((24, 3, 3))
    for j in range(24):
        matmul_tn(last[j], source[j], offset[j])
    turn = _yaw(yaw)
    x, rv, local, tmp, tmp2 = np.empty(72), np.empty(3), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for f in range(pred.shape[0]):
        for d in range(72):
            x[d] = pred[f, d] * std[d] + mean[d]
        for j in free:
            rotvec_to_rotmat(x[3 * j : 3 * j + 3], local)
            if j == 0:
                if canonical_yaw:
                    matmul(turn, local, tmp2)
                    local[:] = tmp2
                matmul(local, offset[0], tmp2)
            else:
                matmul(local, offset[j], tmp)
                matmul_tn(offset[rig.parents[j]], tmp, tmp2)
            rotmat_to_rotvec(tmp2, rv)
            for k in range(3):
                out[f, 3 * j + k] = rv[k]
        for d in hold:
            out[f, d] = held[d]
