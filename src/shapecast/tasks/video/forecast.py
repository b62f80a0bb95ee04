"""The forecasting policy of the video pipeline: which frames the model sees, and how a fitted
body is brought into the range of the training data first."""

from __future__ import annotations

import numpy as np

from shapecast.data.motion import Motion
from shapecast.data.resample import resample_motion
from shapecast.errors import InputError
from shapecast.forecast.predictor import Predictor, load_predictor
from shapecast.video.fit import FitResult

__all__ = [
    "video_predictor",
    "forecast_latest",
    "forecast_sliding",
    "latest_segment",
    "in_training_range",
    "HELD_BELOW_STD",
    "CLIP_AT_STD",
]


def video_predictor(checkpoint: str | None) -> tuple[Predictor, str]:
    """(Predictor, note): the checkpoint given, else the bundled one, else the zero-velocity baseline."""
    if checkpoint is not None:
        return load_predictor(checkpoint), ""
    try:
        return load_predictor(None), ""
    except InputError:
        note = "no bundled checkpoint in this install: forecasting with the zero-velocity baseline"
        return Predictor.from_model("zero_velocity", fps=25.0, past_frames=10), note


def _pad_front(motion: Motion, frames: int) -> Motion:
    if motion.num_frames >= frames:
        return motion
    k = frames - motion.num_frames
    return motion.replace(
        poses=np.concatenate([np.repeat(motion.poses[:1], k, 0), motion.poses]),
        trans=np.concatenate([np.repeat(motion.trans[:1], k, 0), motion.trans]),
    )


def latest_segment(fit: FitResult) -> np.ndarray:
    last = fit.segment.max()
    return np.flatnonzero(fit.segment == last)


# The training data keep some joint axes almost still (retargeted CMU: elbow twist, the knees'
# side axes, the hands); a fitted body moves them a little, which after normalisation by a tiny
# std is far outside anything the model saw. Such axes are held at the fitted value, and every
# other input is clipped to the training range, before the model sees it.
HELD_BELOW_STD = 0.01
CLIP_AT_STD = 5.0


def in_training_range(predictor, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """features (..., D) -> the model's input (..., D) and the (D,) mask of held axes."""
    mean, std = predictor.mean.cpu().numpy(), predictor.std.cpu().numpy()
    held = std < HELD_BELOW_STD
    x = np.clip(features, mean - CLIP_AT_STD * std, mean + CLIP_AT_STD * std)
    x[..., held] = mean[held]
    return x.astype(np.float32), held


def forecast_latest(motion: Motion, fit: FitResult, predictor, seconds: float) -> Motion:
    """Observed window of the latest segment + ``seconds`` of prediction, at the model's fps."""
    idx = latest_segment(fit)
    seg = resample_motion(motion.slice(int(idx[0]), int(idx[-1]) + 1), predictor.fps)
    frames = max(1, int(round(seconds * predictor.fps)))
    window = _pad_front(seg.slice(max(0, seg.num_frames - predictor.past_frames)), predictor.past_frames)
    t = window.num_frames
    x, held = in_training_range(predictor, window.poses.reshape(t, 72))
    out = predictor.predict(window.replace(poses=x.reshape(t, 24, 3)), frames)
    poses = out.poses.reshape(-1, 72).copy()
    poses[:t] = window.poses.reshape(t, 72)
    poses[t:, held] = poses[t - 1, held]
    return out.replace(poses=poses.reshape(-1, 24, 3))


def forecast_sliding(motion: Motion, fit: FitResult, predictor, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """A forecast after every model-rate frame of every segment, windows padded at segment starts.

    Returns poses (N, F, 24, 3) and (N,) the video frame index each forecast starts after."""
    frames = max(1, int(round(seconds * predictor.fps)))
    out, starts = [], []
    p = predictor.past_frames
    for s in range(int(fit.segment.max()) + 1):
        idx = np.flatnonzero(fit.segment == s)
        seg = resample_motion(motion.slice(int(idx[0]), int(idx[-1]) + 1), predictor.fps)
        feats = seg.poses.reshape(seg.num_frames, 72)
        padded = np.concatenate([np.repeat(feats[:1], p - 1, 0), feats])
        windows = np.lib.stride_tricks.sliding_window_view(padded, (p, 72))[:, 0]  # (N, p, 72)
        for start in range(0, len(windows), 256):
            chunk = windows[start : start + 256]
            x, held = in_training_range(predictor, chunk)
            pred = predictor.predict_features(x, frames)
            pred[..., held] = chunk[:, -1:, held]
            out.append(pred)
        starts.append(idx[0] + np.round(np.arange(seg.num_frames) * motion.fps / predictor.fps).astype(int))
    return np.concatenate(out).reshape(-1, frames, 24, 3), np.concatenate(starts)
