"""Timelines: predictions aligned to the ground truth's frames, and the frames an output shows."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from shapecast.data.motion import Motion
from shapecast.errors import InputError

__all__ = ["observed_count", "aligned", "aligned_positions", "output_frames", "forecast_frames", "strip_frames"]


def observed_count(gt: Motion, predictions: Mapping[str, Motion], observed_frames: int | None) -> int | None:
    if observed_frames is not None:
        return int(observed_frames)
    if gt.predicted_from is not None:
        return gt.predicted_from
    starts = {p.predicted_from for p in predictions.values() if p.predicted_from}
    return min(starts) if starts else None


def aligned(gt: Motion, pred: Motion, name: str, n_obs: int | None) -> tuple[Motion, np.ndarray]:
    """``pred`` on the ground truth's timeline (gt.num_frames frames) and its predicted mask.

    A prediction with ``predicted_from > 0`` starts with its observed frames, at the ground truth's
    frame 0 (what ``Predictor.predict`` returns); one without is forecast only and starts right
    after the ground truth's observed frames. Frames it lacks are the ground truth's (before) or
    its last frame held (after).
    """
    if abs(pred.fps - gt.fps) > 1e-3 * gt.fps:
        raise InputError(
            f"prediction {name!r} is at {pred.fps:g} fps, the ground truth at {gt.fps:g} fps", pred.source or None
        )
    if pred.predicted_from:
        start = 0
    elif n_obs is None:
        raise InputError(
            f"prediction {name!r} holds only forecast frames: say where they start "
            "(ground truth's predicted_from or observed_frames)",
            pred.source or None,
        )
    else:
        start = n_obs
    src = np.arange(gt.num_frames) - start
    own = src >= 0
    src = np.clip(src, 0, pred.num_frames - 1)
    poses = np.where(own[:, None, None], pred.poses[src], gt.poses)
    trans = np.where(own[:, None], pred.trans[src], gt.trans)
    predicted = own & pred.is_predicted[src] if start == 0 else own
    return Motion(poses, pred.betas, trans, gt.fps, pred.gender, source=pred.source), predicted


def aligned_positions(
    gt: torch.Tensor, pred: torch.Tensor, name: str, n_obs: int | None
) -> tuple[torch.Tensor, np.ndarray]:
    """Joint positions ``pred`` (T, J, 3) on the ground truth's timeline ``gt`` (T, J, 3), or
    (T', J, 3) forecast-only frames starting at ``n_obs`` (the ground truth's before, the last held
    after), and its predicted mask (T,)."""
    t = gt.shape[0]
    if pred.shape[0] == t:
        full, own = pred, np.ones(t, bool)
    else:
        if n_obs is None:
            raise InputError(f"prediction {name!r} has {pred.shape[0]} frames, not {t}: give predicted_from")
        src = np.clip(np.arange(t) - n_obs, 0, pred.shape[0] - 1)
        own = np.arange(t) >= n_obs
        full = torch.where(torch.as_tensor(own)[:, None, None], pred[src], gt)
    return full, own & (np.arange(t) >= (n_obs if n_obs is not None else 0))


def output_frames(
    num_frames: int, src_fps: float, fps: float | None, frames, max_fps: float | None
) -> tuple[np.ndarray, float]:
    """Frame indices to render and the output rate: ``fps`` below the motion's rate skips frames."""
    idx = np.arange(num_frames)
    if frames is not None:
        idx = idx[frames] if isinstance(frames, slice) else np.asarray(list(frames), dtype=int)
        if idx.size == 0 or idx.min() < 0 or idx.max() >= num_frames:
            raise InputError(f"frames must select frames within 0..{num_frames - 1}")
    want = src_fps if fps is None else float(fps)
    if max_fps is not None:
        want = min(want, max_fps)
    step = max(1, math.ceil(src_fps / want - 1e-6)) if want < src_fps else 1
    return idx[::step], src_fps / step


def forecast_frames(n_obs: int | None, fps: float) -> slice | None:
    """The frames an animation of a forecast shows by default: the last observed second, then the
    forecast (a forecast of a long recording would otherwise replay all of it first). None (every
    frame) when nothing is marked observed."""
    return None if not n_obs else slice(max(n_obs - round(fps), 0), None)


def strip_frames(
    num_frames: int, fps: float, n_obs: int | None, offsets: Sequence[int], source
) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """The frames of a strip (N,) and their headers: ``offsets`` after the last observed frame, or,
    with nothing observed (``n_obs`` None), ``len(offsets)`` frames spread evenly over the motion."""
    if n_obs is None:
        idx = np.unique(np.linspace(0, num_frames - 1, min(len(offsets), num_frames)).round().astype(int))
        return idx, [(f"frame {i}", f"{i / fps:.2f} s") for i in idx]
    if n_obs < 1:
        raise InputError("a strip needs observed frames: predicted_from (or observed_frames) of 0 leaves none", source)
    kept = [int(o) for o in offsets if n_obs - 1 + int(o) < num_frames]
    if not kept:
        raise InputError(f"no strip frame falls inside the {num_frames} frames", source)
    return np.array([n_obs - 1 + o for o in kept]), [(f"+{o}", f"{o / fps * 1000:.0f} ms") for o in kept]
