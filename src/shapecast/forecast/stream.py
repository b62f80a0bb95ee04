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

Cost: for smpl72 models trained on canonical SMPL poses (the bundled ones) on the CPU, the steps
of ``ForecastSteps`` run as their compiled twin (``forecast.steps_numba.WindowForecast``: per-frame
terms in a ring buffer beside the frames, a few numba kernels per forecast; same numbers to float
rounding, ~1e-6 rad, tests/test_live.py, tests/test_forecast_steps_numba.py): about 0.2 ms a
forecast besides the network, and a push with its slerp ~0.02 ms. A window the range check flags
and other representations go through ``Predictor.predict_features``. ``backend="onnx"`` runs the
network alone through onnxruntime (``forecast.onnx_network``). The kernels are compiled, or loaded
from numba's cache, when a Forecaster is made, so no push or forecast waits for them: compiling (a
machine's first Forecaster, or the first after steps_numba.py changes) takes ~13 s under load,
loading (a process's first) ~0.45 s, mostly numba's own start.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
import torch

from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.errors import InputError
from shapecast.forecast.steps_numba import WindowForecast
from shapecast.geometry.rotations_numba import rotvec_slerp

__all__ = ["Forecaster"]

_EPS = 1e-9  # as shapecast.data.resample: a time within 1e-9 frames of an input frame takes that frame


class Forecaster:
    """predictor: a ``Predictor``; input_fps: the stream's frame rate, used when ``push`` is given
    no timestamp (None: every push needs ``t_s``); max_gap_s: the longest gap between two pushes
    that is bridged (longer: the buffer restarts); pad: forecast from fewer than ``past_frames``
    frames by repeating the first; backend: the network's, "torch" (exact) or "onnx" (onnxruntime,
    exported on the first forecast of each length; equal to torch to ~1e-5, docs/live.md)."""

    def __init__(
        self,
        predictor,
        input_fps: float | None = None,
        max_gap_s: float = 0.5,
        pad: bool = False,
        backend: str = "torch",
    ):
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
        self._rot = np.array(self.rep.rotation_dims, np.int64).reshape(
            -1, 3
        )  # slerped; the other columns (and trans) linearly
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
            raise InputError(
                "the onnx backend is for smpl72 models trained on canonical SMPL poses, on the CPU",
                predictor.source or None,
            )
        if backend == "onnx":
            from shapecast.forecast.onnx_network import OnnxNetwork

            network = OnnxNetwork(predictor)
        else:
            network = _torch_network(predictor)
        self.network = network
        self._fast = WindowForecast(predictor, self.capacity, network) if fast else None
        _between(
            self._buf[0], self._buf[0], 0.5, self._rot, np.empty(width, np.float32)
        )  # compiled (or loaded) now, not at a push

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
        """The frame at weight w (0..1) from a to b (width,): rotation columns by slerp, the rest linearly."""
        out = np.empty_like(a)
        _between(a, b, w, self._rot, out)
        return out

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
                raise InputError(
                    f"{self.predictor.model_name} needs {past} frames at {self.fps:g} fps, the stream has "
                    f"{self._count} so far"
                )
            win = np.concatenate([np.repeat(win[:1], past - len(win), 0), win])
        feats = win[:, : self.dim]
        pred = self._fast_forecast(win, frames, action) if self._fast is not None else None
        if pred is None:
            pred = self.predictor.predict_features(feats, frames, action)
        if self.smpl:
            motion = Motion(poses=feats, trans=win[:, self.dim :], betas=self.betas, fps=self.fps, source="<stream>")
        else:
            motion = SkeletonMotion(features=feats, representation=self.rep.name, fps=self.fps, source="<stream>")
        out = motion.extended(pred)
        self._cache = (key, out)
        return out

    def _fast_forecast(self, win: np.ndarray, frames: int, action) -> np.ndarray | None:
        """``predict_features`` of the window win (past_frames, 75) (poses, trans; padded or not) by
        the per-frame terms (None: flagged by the range check)."""
        if frames < 1:
            raise InputError(f"frames must be >= 1, got {frames}", self.predictor.source or None)
        first = max(self._fast.done, self._count - self.buffered)  # the frames whose terms are not in yet
        if first < self._count:
            self._fast.add(win[first - self._count :], first)
        return self._fast(win[-self.predictor.past_frames :], self._count, frames, action)


@numba.njit(cache=True, nogil=True)
def _between(a, b, w, rot, out):
    """The frame at weight w (0..1) from a to b (width,) float32 -> out (width,): the rotation
    columns rot (R, 3) by slerp, the others linearly."""
    for d in range(a.shape[0]):
        out[d] = (1 - w) * a[d] + w * b[d]
    ra, rb, r = np.empty(3), np.empty(3), np.empty(3)
    for i in range(rot.shape[0]):
        for k in range(3):
            ra[k], rb[k] = a[rot[i, k]], b[rot[i, k]]
        rotvec_slerp(ra, rb, w, r)
        for k in range(3):
            out[rot[i, k]] = r[k]


def _torch_network(predictor) -> Callable[[np.ndarray, int, str | None], np.ndarray]:
    """(T, D) normalised float32, frames, action -> (frames, D) normalised: the predictor's network in torch."""

    def run(norm: np.ndarray, frames: int, action) -> np.ndarray:
        with torch.inference_mode():
            return predictor.model(torch.from_numpy(norm)[None], frames, predictor._action_ids(action, 1))[0].numpy()

    return run
