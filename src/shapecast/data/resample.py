"""Changing the frame rate of motion.

An integer ratio (50 -> 25, 120 -> 30) keeps every k-th frame, starting with the first, exactly as
the benchmarks subsample. Any other ratio (120 -> 25, 30 -> 25, or upsampling) samples the motion
at times 0, 1/fps, ... up to the last frame: rotations by geodesic interpolation on SO(3) (slerp
between the two neighbouring frames), positions linearly.
"""

from __future__ import annotations

import numpy as np
import torch

from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.data.representation import Representation
from shapecast.errors import InputError
from shapecast.geometry.rotations import rotvec_slerp

__all__ = [
    "integer_step",
    "sample_times",
    "resample_rotvecs",
    "resample_linear",
    "resample_features",
    "resample_motion",
    "resample",
]


def integer_step(src_fps: float, dst_fps: float) -> int | None:
    """k if ``src_fps`` is k times ``dst_fps`` (k >= 1 integer), else None."""
    ratio = src_fps / dst_fps
    k = round(ratio)
    return k if k >= 1 and abs(ratio - k) < 1e-6 * ratio else None


def sample_times(num_frames: int, src_fps: float, dst_fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Source positions of the output frames: (lower index (N,), weight of the next frame (N,))."""
    if src_fps <= 0 or dst_fps <= 0:
        raise ValueError("fps must be > 0")
    n = int(np.floor((num_frames - 1) * dst_fps / src_fps + 1e-9)) + 1
    pos = np.arange(n, dtype=np.float64) * (src_fps / dst_fps)
    lower = np.minimum(np.floor(pos + 1e-9).astype(np.int64), max(num_frames - 2, 0))
    weight = np.clip(pos - lower, 0.0, 1.0)
    if num_frames == 1:
        lower, weight = np.zeros(n, np.int64), np.zeros(n)
    return lower, weight


def resample_rotvecs(rotvecs: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """(T, ..., 3) axis-angle -> (T', ..., 3) at ``dst_fps`` (slerp; every k-th frame if k integer)."""
    k = integer_step(src_fps, dst_fps)
    if k is not None:
        return rotvecs[::k]
    lower, weight = sample_times(rotvecs.shape[0], src_fps, dst_fps)
    out = rotvecs[lower].copy()  # frames that fall on a source frame are copied exactly
    mid = np.flatnonzero(weight > 1e-9)
    if len(mid):
        upper = np.minimum(lower[mid] + 1, rotvecs.shape[0] - 1)
        r = torch.from_numpy(np.ascontiguousarray(rotvecs))  # float32 input stays float32 (2x faster)
        w = (
            torch.as_tensor(weight[mid], dtype=r.dtype)
            .reshape(-1, *([1] * (r.ndim - 2)))
            .expand(len(mid), *r.shape[1:-1])
        )
        out[mid] = rotvec_slerp(r[lower[mid]], r[upper], w).numpy()
    return out


def resample_linear(values: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """(T, ...) positions -> (T', ...) at ``dst_fps`` (linear; every k-th frame if k integer)."""
    k = integer_step(src_fps, dst_fps)
    if k is not None:
        return values[::k]
    lower, weight = sample_times(values.shape[0], src_fps, dst_fps)
    upper = np.minimum(lower + 1, values.shape[0] - 1)
    w = weight.reshape(-1, *([1] * (values.ndim - 1)))
    return ((1 - w) * values[lower] + w * values[upper]).astype(values.dtype)


def resample_features(features: np.ndarray, rep: Representation, src_fps: float, dst_fps: float) -> np.ndarray:
    """(T, D) flat features of ``rep`` -> (T', D): rotation columns on SO(3), translation (and joint
    positions) linearly."""
    k = integer_step(src_fps, dst_fps)
    if k is not None:
        return features[::k]
    out = np.empty((sample_times(features.shape[0], src_fps, dst_fps)[0].shape[0], features.shape[1]), features.dtype)
    rot = list(rep.rotation_dims)
    if rot:
        rotvecs = features[:, rot].reshape(features.shape[0], len(rot) // 3, 3)
        out[:, rot] = resample_rotvecs(rotvecs, src_fps, dst_fps).reshape(out.shape[0], -1)
    other = [c for c in range(features.shape[1]) if c not in set(rot)]
    if other:
        out[:, other] = resample_linear(features[:, other], src_fps, dst_fps)
    return out


def resample_motion(motion: Motion, fps: float) -> Motion:
    """SMPL Motion at a new frame rate (poses on SO(3), trans linearly)."""
    if fps == motion.fps:
        return motion
    if not fps > 0:
        raise InputError(f"target fps must be > 0, got {fps}", motion.source or None)
    poses = resample_rotvecs(motion.poses, motion.fps, fps)
    trans = resample_linear(motion.trans, motion.fps, fps)
    return motion.replace(
        poses=poses,
        trans=trans,
        fps=fps,
        predicted_from=_resampled_index(motion.predicted_from, motion.fps, fps, len(poses)),
    )


def _resampled_index(predicted_from: int | None, src_fps: float, fps: float, num_frames: int) -> int | None:
    """The first predicted frame at ``fps``: the first at or after the same time."""
    return None if predicted_from is None else min(int(np.ceil(predicted_from * fps / src_fps)), num_frames)


def resample(motion: Motion | SkeletonMotion, fps: float | None) -> Motion | SkeletonMotion:
    """Either kind of motion at ``fps`` (None: unchanged)."""
    if fps is None or fps == motion.fps:
        return motion
    if motion.representation == Motion.representation:
        return resample_motion(motion, fps)
    if not fps > 0:
        raise InputError(f"target fps must be > 0, got {fps}", motion.source or None)
    features = resample_features(motion.features, motion.rep, motion.fps, fps)
    return motion.replace(
        features=features,
        fps=fps,
        predicted_from=_resampled_index(motion.predicted_from, motion.fps, fps, len(features)),
    )
