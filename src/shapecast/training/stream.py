"""``Forecaster``: a ``Predictor`` fed one frame at a time, as a camera or a game engine delivers them.

    f = Forecaster(Predictor.load(), input_fps=30)
    for poses, trans in stream:                 # poses (24, 3), trans (3,)
        f.push(poses, trans=trans)              # timestamps i / input_fps; or push(..., t_s=...)
        if f.ready:
            future = f.forecast(25)             # Motion: the buffered past + 25 predicted frames

What it keeps: a fixed ring buffer of the last ``capacity`` frames at the model's frame rate
(``past_frames``, or the 0.2 s the translation's velocity needs if longer), preallocated; a push and
a forecast cost the same after ten frames as after ten hours.

Frame rate: the model-rate frames are the times t0, t0 + 1/fps, ... of the current segment (t0 its
first frame's timestamp), each sampled from the two input frames around it: rotations by slerp,
translation and joint positions linearly, and copied exactly where a time falls on an input frame.
That is what ``shapecast.data.resample`` does to a whole clip, so ``forecast`` gives the numbers
``Predictor.predict`` gives for the same past (``tests/test_live.py``).

Gaps: two consecutive pushes at most ``max_gap_s`` apart are bridged (the model-rate frames between
them are interpolated as above: slerp at constant angular velocity across the gap); a longer gap
starts a new segment: the buffer is emptied and the grid restarts at the new frame (``resets``
counts them). Until the segment holds ``past_frames`` frames, ``forecast`` raises ``InputError``,
or with ``pad=True`` repeats the segment's first frame in front (as ``shapecast video`` does).

The forecast continues from the latest model-rate frame (``latest_time_s``), which is the latest
input frame's time or up to one model frame before it; predicted frame k is at
``latest_time_s + k / fps``.

Cost: for smpl72 models trained on canonical SMPL poses (the bundled ones) on the CPU, each
model-rate frame's share of the canonical poses (its FK, trunk, collars, feet, bone directions and
hinge-axis terms) is computed once, in numpy float64, and kept in ring buffers beside the frames;
a forecast sums the hinge terms over the window, finishes the limbs and runs the steps of
``ForecastSteps`` in a few dozen numpy calls (``_WindowForecast``): the same numbers to float
rounding (~1e-6 rad; tests/test_live.py). A window the range check flags, a padded one and other
representations go through ``Predictor.predict_features``. ``backend="onnx"`` runs the network
alone through onnxruntime (``training.onnx_network``).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS, smpl_skeleton
from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.errors import InputError
from shapecast.geometry.rotations import rotvec_slerp
from shapecast.geometry.rotations_numpy import rotmat_to_rotvec, rotvec_to_rotmat, shortest_arc, unit
from shapecast.retarget.canonical import HINGE_MIN_BEND_DEG, HINGE_MIN_WEIGHT, HINGE_REST_AXES, LIMBS
from shapecast.training.predictor import RangeCheck

__all__ = ["Forecaster"]

_EPS = 1e-9  # as shapecast.data.resample: a time within 1e-9 frames of an input frame takes that frame


class Forecaster:
    """predictor: a ``Predictor``; input_fps: the stream's frame rate, used when ``push`` is given
    no timestamp (None: every push needs ``t_s``); max_gap_s: the longest gap between two pushes
    that is bridged (longer: the buffer restarts); pad: forecast from fewer than ``past_frames``
    frames by repeating the first; backend: the network's, "torch" (exact) or "onnx" (onnxruntime,
    exported on the first forecast of each length; equal to torch to ~1e-5, docs/live.md)."""

    def __init__(self, predictor, input_fps: float | None = None, max_gap_s: float = 0.5, pad: bool = False, backend: str = "torch"):
        if input_fps is not None and not (np.isfinite(input_fps) and input_fps > 0):
            raise InputError(f"input_fps must be > 0, got {input_fps}")
        if not max_gap_s >= 0:
            raise InputError(f"max_gap_s must be >= 0, got {max_gap_s}")
        self.predictor = predictor
        self.rep = predictor.rep
        self.fps = float(predictor.fps)
        self.input_fps = None if input_fps is None else float(input_fps)
        self.max_gap_s = float(max_gap_s)
        self.pad = pad
        self.smpl = self.rep.name == Motion.representation
        self.dim = self.rep.dim
        # Motion.extended continues the translation at the velocity of the last 0.2 s.
        self.capacity = max(predictor.past_frames, round(0.2 * self.fps) + 1)
        width = self.dim + (3 if self.smpl else 0)  # features, then trans (smpl72)
        # Each frame is written twice, at i and i + capacity: the last ``capacity`` frames are
        # always one contiguous slice, read without a copy.
        self._buf = np.zeros((2 * self.capacity, width), np.float32)
        self._rot = np.array(self.rep.rotation_dims, int)  # slerped; the other columns (and trans) linearly
        self.betas = np.zeros(10, np.float32)
        self.pushed = 0  # frames pushed since construction
        self.resets = 0  # segments started after a long gap
        self._count = 0  # model-rate frames in the current segment
        self._t0 = 0.0
        self._last: np.ndarray | None = None  # the latest input frame (width,) and its time
        self._last_t = 0.0
        self._version = 0  # changes with every change of what forecast reads
        self._cache: tuple | None = None
        if backend not in ("torch", "onnx"):
            raise InputError(f"backend must be torch or onnx, got {backend!r}")
        # smpl72 windows of a canonical-pose model on the CPU take the fast path (below); others predict_features.
        fast = self.smpl and predictor.canonical_smpl and predictor.device.type == "cpu"
        if backend == "onnx" and not fast:
            raise InputError("the onnx backend is for smpl72 models trained on canonical SMPL poses, on the CPU", predictor.source or None)
        if backend == "onnx":
            from shapecast.training.onnx_network import OnnxNetwork

            network = OnnxNetwork(predictor)
        else:
            network = _torch_network(predictor)
        self.network = network
        self._fast = _WindowForecast(predictor, self.capacity, network) if fast else None

    def __repr__(self) -> str:
        return f"Forecaster({self.predictor!r}, capacity={self.capacity}, buffered={self.buffered})"

    @property
    def buffered(self) -> int:
        """Model-rate frames in the buffer (at most ``capacity``)."""
        return min(self._count, self.capacity)

    @property
    def ready(self) -> bool:
        """``forecast`` can run: enough frames (or ``pad`` and at least one)."""
        return self._count >= (1 if self.pad else self.predictor.past_frames)

    @property
    def latest_time_s(self) -> float:
        """Time of the latest model-rate frame, the one the forecast continues from."""
        if not self._count:
            raise InputError("no frame pushed yet")
        return self._t0 + (self._count - 1) / self.fps

    def reset(self) -> None:
        """Forget the past (the next push starts a new segment)."""
        self._count, self._last = 0, None
        self._version += 1
        if self._fast is not None:
            self._fast.done = 0

    def _row(self, frame, trans, betas) -> tuple[np.ndarray, np.ndarray | None]:
        """One input frame -> (width,) float32 (features, then trans for smpl72) and its betas (10,) or None."""
        f = np.asarray(frame, np.float32).reshape(-1)
        if f.shape != (self.dim,):
            what = "SMPL poses (24, 3) or (72,)" if self.smpl else f"{self.rep.name} features ({self.dim},)"
            raise InputError(f"a frame must be {what}, got {tuple(np.shape(frame))}", self.predictor.source or None)
        if self.smpl:
            t = np.zeros(3, np.float32) if trans is None else np.asarray(trans, np.float32).reshape(-1)
            if t.shape != (3,):
                raise InputError(f"trans must be (3,), got {tuple(np.shape(trans))}")
            f = np.concatenate([f, t])
            if betas is not None:
                betas = np.asarray(betas, np.float32).reshape(-1)
                if betas.shape != (10,) or not np.isfinite(betas).all():
                    raise InputError(f"betas must be 10 finite values, got {tuple(np.shape(betas))}")
        elif trans is not None or betas is not None:
            raise InputError(f"trans and betas belong to smpl72 frames; {self.rep.name} features carry their own root")
        if not np.isfinite(f).all():
            raise InputError("frame contains NaN or Inf")
        return f, betas

    def _append(self, row: np.ndarray) -> None:
        i = self._count % self.capacity
        self._buf[i] = row
        self._buf[i + self.capacity] = row
        self._count += 1
        self._version += 1

    def _between(self, a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
        """The frame at weight w (0..1) from a to b: rotation columns by slerp, the rest linearly."""
        out = (1 - w) * a + w * b
        if self._rot.size:
            ra, rb = (torch.from_numpy(np.ascontiguousarray(x[self._rot]).reshape(-1, 3)) for x in (a, b))
            out[self._rot] = rotvec_slerp(ra, rb, torch.full(ra.shape[:1], w, dtype=ra.dtype)).reshape(-1).numpy()
        return out.astype(np.float32)

    def push(self, frame, t_s: float | None = None, trans=None, betas=None) -> int:
        """Add one input frame: smpl72 poses (24, 3) / (72,) with ``trans`` (3,) metres and optionally
        ``betas`` (10,) (kept until changed), or a ``(D,)`` feature vector of the predictor's
        representation (joint positions: (J, 3) or (3J,)). ``t_s``: its timestamp in seconds (default
        ``pushed / input_fps``), increasing. Returns how many model-rate frames it completed."""
        if t_s is None:
            if self.input_fps is None:
                raise InputError("push needs a timestamp t_s (the Forecaster has no input_fps)")
            t_s = self.pushed / self.input_fps
        t = float(t_s)
        if not np.isfinite(t):
            raise InputError(f"timestamp must be finite, got {t_s}")
        row, betas = self._row(frame, trans, betas)
        if self._last is not None and t <= self._last_t:
            raise InputError(f"timestamps must increase: {t:g} s after {self._last_t:g} s")
        self.pushed += 1
        if betas is not None and not np.array_equal(betas, self.betas):
            self.betas = betas
            self._version += 1
        if self._last is None or t - self._last_t > self.max_gap_s:
            self.resets += self._last is not None
            self._count, self._t0 = 0, t
            if self._fast is not None:
                self._fast.done = 0
            self._append(row)
            self._last, self._last_t = row, t
            return 1
        added = 0
        span = t - self._last_t
        while (g := self._t0 + self._count / self.fps) <= t + _EPS / self.fps:
            w = (g - self._last_t) / span
            self._append(row if w >= 1 - _EPS else self._last if w <= _EPS else self._between(self._last, row, w))
            added += 1
        self._last, self._last_t = row, t
        return added

    def window(self) -> np.ndarray:
        """(N, width) the buffered model-rate frames, oldest first (a view: copy to keep)."""
        n = self.buffered
        start = (self._count - n) % self.capacity
        return self._buf[start : start + n]

    def forecast(self, frames: int = 25, action: str | None = None) -> Motion | SkeletonMotion:
        """The buffered past (``buffered`` model-rate frames; padded in front to
        ``past_frames`` with ``pad``) with ``frames`` predicted frames appended (``predicted_from``
        marks the first), at the model's fps: what ``Predictor.predict`` returns for this past.
        Repeated calls without a new model-rate frame return the same object."""
        key = (self._version, frames, action)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        if not self._count:
            raise InputError("no frame pushed yet")
        past = self.predictor.past_frames
        win = self.window()
        if self._count < past:
            if not self.pad:
                raise InputError(f"{self.predictor.model_name} needs {past} frames at {self.fps:g} fps, the stream has {self._count} so far")
            win = np.concatenate([np.repeat(win[:1], past - len(win), 0), win])
        feats = win[:, : self.dim]
        pred = self._fast_forecast(feats, frames, action) if self._fast is not None and self._count >= past else None
        if pred is None:
            pred = self.predictor.predict_features(feats, frames, action)
        if self.smpl:
            motion = Motion(poses=feats, trans=win[:, self.dim :], betas=self.betas, fps=self.fps, source="<stream>")
        else:
            motion = SkeletonMotion(features=feats, representation=self.rep.name, fps=self.fps, source="<stream>")
        out = motion.extended(pred)
        self._cache = (key, out)
        return out

    def _fast_forecast(self, feats: np.ndarray, frames: int, action) -> np.ndarray | None:
        """``predict_features`` of the full window feats (N, 72) by the per-frame terms (None: flagged by the range check)."""
        if frames < 1:
            raise InputError(f"frames must be >= 1, got {frames}", self.predictor.source or None)
        n, past = len(feats), self.predictor.past_frames
        first = max(self._fast.done, self._count - n)  # the frames whose terms are not in yet
        if first < self._count:
            self._fast.add(feats[first - self._count :], first)
        start = (self._count - past) % self.capacity
        return self._fast(feats[-past:], start, frames, action)


# --- The window's forecast in numpy float64, from per-frame terms computed once per frame ------
# The same steps as ``ForecastSteps`` (canonical SMPL poses as ``retarget.canonical_globals`` makes
# them of SMPL's own skeleton, canonical yaw, the network, yaw back, onto the input's own form,
# held columns) at a few dozen numpy calls instead of some thousand torch ones: on 50 frames the
# cost is per call, not per element. tests/test_live.py holds it equal to ``Predictor.predict``.


def _frame(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., 3) unit primary x, secondary s -> (..., 3, 3) columns (x, s made orthogonal, their cross)."""
    y = unit(s - (s * x).sum(-1, keepdims=True) * x)
    return np.stack([x, y, np.cross(x, y)], -1)


def _t(m: np.ndarray) -> np.ndarray:
    return np.swapaxes(m, -1, -2)


_TRUNK = [0, 3, 6, 9, 12, 15, 13, 14]  # pelvis, spine1-3, neck, head, collars: no hinge in their locals
_TRUNK_PARENTS = [0, 0, 3, 6, 9, 12, 9, 9]
_FEET, _HANDS = [0, 2], [1, 3]  # LIMBS: left leg, left arm, right leg, right arm


class _WindowForecast:
    """The fast forecast of smpl72 windows for a predictor trained on canonical SMPL poses: per-frame
    terms (``add``, each model-rate frame once) kept in ring buffers like the Forecaster's, and the
    forecast of the last T of them (``__call__``)."""

    def __init__(self, predictor, capacity: int, network):
        skeleton = smpl_skeleton()
        self.p, self.capacity, self.network = predictor, capacity, network
        self.mean, self.std = (v.cpu().numpy().astype(np.float64) for v in (predictor.mean, predictor.std))  # (72,) each
        self.offsets = np.asarray(skeleton.offsets_m, np.float64)
        rest = np.asarray(skeleton.rest_positions_m(), np.float64)
        depth = []
        for q in SMPL_PARENTS:
            depth.append(0 if q < 0 else depth[q] + 1)
        self.levels = [([j for j in range(24) if depth[j] == d], [SMPL_PARENTS[j] for j in range(24) if depth[j] == d]) for d in range(1, max(depth) + 1)]
        self.parents = np.array([max(q, 0) for q in SMPL_PARENTS])
        limbs = np.array(LIMBS)  # (4, 4): upper, middle, end, distal joint per limb
        self.limbs = limbs
        up, mid, end, dist = limbs.T
        self.n0 = np.array([HINGE_REST_AXES[SMPL_JOINT_NAMES[j]] for j in up])  # also the fallback axis: SMPL is the source rig
        self.f0_upper = _frame(unit(rest[mid] - rest[up]), self.n0)
        self.f0_middle = _frame(unit(rest[end] - rest[mid]), self.n0)
        self.rest_distal = rest[dist] - rest[end]
        self.f0_feet = _frame(unit(self.rest_distal[_FEET]), (rest[mid] - rest[end])[_FEET])
        self.rest_collar = rest[[16, 17]] - rest[[13, 14]]
        self.limb_parents = np.array([SMPL_PARENTS[j] for j in up])
        self.min_sin = np.sin(np.deg2rad(HINGE_MIN_BEND_DEG))
        shapes = {"g": (24, 3, 3), "c": (8, 3, 3), "trunk": (8, 3), "upper_g": (4, 3, 3), "ua": (4, 3), "ub": (4, 3),
                  "w": (4,), "wl": (4, 3), "feet": (2, 3, 3), "hand_dir": (2, 3)}  # fmt: skip
        self.terms = {k: np.zeros((2 * capacity, *s)) for k, s in shapes.items()}
        self.done = 0  # model-rate frames of the segment whose terms are in

    def add(self, rows: np.ndarray, first: int) -> None:
        """rows (n, 72): model-rate frames first, first + 1, ... of the segment -> their terms."""
        n = len(rows)
        local = rotvec_to_rotmat(rows.reshape(n, 24, 3).astype(np.float64))
        g, pos = np.empty_like(local), np.empty((n, 24, 3))
        g[:, 0], pos[:, 0] = local[:, 0], self.offsets[0]
        for js, ps in self.levels:
            pos[:, js] = pos[:, ps] + (g[:, ps] @ self.offsets[js][..., None])[..., 0]
            g[:, js] = g[:, ps] @ local[:, js]
        # Trunk (canonical_globals): the pelvis -> chest and chest -> head turns shared evenly.
        c = np.empty((n, 24, 3, 3))
        c[:, 0] = g[:, 0]
        step = rotvec_to_rotmat(rotmat_to_rotvec(_t(g[:, 0]) @ g[:, 9]) / 3)
        c[:, 3] = c[:, 0] @ step
        c[:, 6] = c[:, 3] @ step
        c[:, 9] = c[:, 6] @ step
        step = rotvec_to_rotmat(rotmat_to_rotvec(_t(c[:, 9]) @ g[:, 15]) / 2)
        c[:, 12] = c[:, 9] @ step
        c[:, 15] = c[:, 12] @ step
        now = (_t(c[:, 9])[:, None] @ (pos[:, [16, 17]] - pos[:, [13, 14]])[..., None])[..., 0]
        c[:, [13, 14]] = c[:, 9, None] @ shortest_arc(self.rest_collar, now)
        up, mid, end, dist = self.limbs.T
        ua, ub = unit(pos[:, mid] - pos[:, up]), unit(pos[:, end] - pos[:, mid])
        normal = np.cross(ua, ub)
        sin = np.sqrt((normal * normal).sum(-1))
        w = np.where(sin > self.min_sin, sin**2, 0.0)
        e, d, m = end[_FEET], dist[_FEET], mid[_FEET]
        terms = {
            "g": g, "c": c[:, _TRUNK], "trunk": rotmat_to_rotvec(_t(c[:, _TRUNK_PARENTS]) @ c[:, _TRUNK]), "upper_g": g[:, up], "ua": ua, "ub": ub, "w": w,
            "wl": w[..., None] * (_t(g[:, up]) @ unit(normal)[..., None])[..., 0],
            "feet": _frame(unit(pos[:, d] - pos[:, e]), pos[:, m] - pos[:, e]) @ _t(self.f0_feet),
            "hand_dir": pos[:, dist[_HANDS]] - pos[:, end[_HANDS]],
        }  # fmt: skip
        terms["trunk"][:, 0] = rotmat_to_rotvec(c[:, 0])  # the root's local is its global
        for k, v in terms.items():
            for i, f in enumerate(range(first, first + n)):
                j = f % self.capacity
                self.terms[k][j] = self.terms[k][j + self.capacity] = v[i]
        self.done = first + n

    def window(self, start: int, n: int) -> dict[str, np.ndarray]:
        return {k: v[start : start + n] for k, v in self.terms.items()}

    def canonical(self, t: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The window's canonical poses (T, 24, 3) and the canonical globals of its last frame (24, 3, 3)."""
        w = t["w"].sum(0)
        axis = np.where((w >= HINGE_MIN_WEIGHT)[:, None], unit(t["wl"].sum(0)), self.n0)  # hinge_axis over the window
        normal = (t["upper_g"] @ axis[..., None])[..., 0]
        upper_r = _frame(t["ua"], normal) @ _t(self.f0_upper)
        mid_g = _frame(t["ub"], normal) @ _t(self.f0_middle)
        end_r = np.empty_like(mid_g)
        end_r[:, _FEET] = t["feet"]
        g = mid_g[:, _HANDS]
        end_r[:, _HANDS] = shortest_arc((g @ self.rest_distal[_HANDS][..., None])[..., 0], t["hand_dir"]) @ g
        limb_g = np.stack([upper_r, mid_g, end_r, end_r], 2)  # (T, 4, 4, 3, 3)
        trunk_g = t["c"]
        parent_g = np.stack([trunk_g[:, [_TRUNK.index(q) for q in self.limb_parents]], upper_r, mid_g, end_r], 2)
        canon = np.empty((len(normal), 24, 3))
        canon[:, _TRUNK] = t["trunk"]
        canon[:, self.limbs.reshape(-1)] = rotmat_to_rotvec(_t(parent_g) @ limb_g).reshape(-1, 16, 3)
        last = np.empty((24, 3, 3))
        last[_TRUNK], last[self.limbs.reshape(-1)] = trunk_g[-1], limb_g[-1].reshape(16, 3, 3)
        return canon, last

    def __call__(self, rows: np.ndarray, start: int, frames: int, action) -> np.ndarray | None:
        """rows (T, 72) the window's raw frames, start: its first slot in the term buffers -> (frames, 72)
        float32 raw forecast, or None where the range check flags the window (the exact path blends it)."""
        p = self.p
        t = self.window(start, len(rows))
        canon, c_last = self.canonical(t)
        if p.range_check:
            nll, weight = p.steps.range_weight(torch.from_numpy(canon.reshape(1, -1, 72).astype(np.float32)))
            p.last_range_check = RangeCheck(nll.numpy(), weight.numpy())
            if p.last_range_check.flagged.any():
                return None
        seen = canon.reshape(-1, 72)
        if p.canonical_yaw:  # the root's canonical global is its source global
            root = t["c"][:, 0]
            yaw = np.arctan2(root[-1, 0, 2], root[-1, 2, 2])
            seen[:, :3] = rotmat_to_rotvec(_yaw(-yaw) @ root)
        pred = self.network(((seen - self.mean) / self.std).astype(np.float32), frames, action).astype(np.float64) * self.std + self.mean
        if p.canonical_yaw:
            pred[:, :3] = rotmat_to_rotvec(_yaw(yaw) @ rotvec_to_rotmat(pred[:, :3]))
        # Onto the input's own form (predictor._onto_input_form): G_pred G_canonical^T G_input of the last frame.
        offset = _t(c_last) @ t["g"][-1]
        local = rotvec_to_rotmat(pred.reshape(-1, 24, 3))
        g = np.empty_like(local)
        g[:, 0] = local[:, 0]
        for js, ps in self.levels:
            g[:, js] = g[:, ps] @ local[:, js]
        g = g @ offset
        local = _t(g[:, self.parents]) @ g
        local[:, 0] = g[:, 0]
        pred = rotmat_to_rotvec(local).reshape(-1, 72)
        if p.hold_dims:
            pred[:, p.hold_dims] = rows[-1, p.hold_dims]
        return pred.astype(np.float32)


def _yaw(angle: float) -> np.ndarray:
    """(3, 3) the turn by ``angle`` radians about +Y."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _torch_network(predictor) -> Callable[[np.ndarray, int, str | None], np.ndarray]:
    """(T, D) normalised float32, frames, action -> (frames, D) normalised: the predictor's network in torch."""

    def run(norm: np.ndarray, frames: int, action) -> np.ndarray:
        with torch.inference_mode():
            return predictor.model(torch.from_numpy(norm)[None], frames, predictor._action_ids(action, 1))[0].numpy()

    return run
