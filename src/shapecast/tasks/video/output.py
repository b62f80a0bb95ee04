"""The pipeline's outputs: what the right panel shows per frame (display), the side-by-side
video, and the ``.npz`` of the fitted motion and its forecast."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from shapecast.body.smpl import smpl_joints_m
from shapecast.data.resample import resample_linear, resample_rotvecs
from shapecast.errors import InputError
from shapecast.fileio import atomic_path
from shapecast.tasks.video.config import VideoConfig, VideoResult
from shapecast.tasks.video.forecast import latest_segment
from shapecast.tasks.video.stages import Stages, timed
from shapecast.video import panel
from shapecast.video.frames import VideoInfo, iter_frames, probe_video

__all__ = ["write_video", "save_npz"]


def _joints(poses: np.ndarray, betas: np.ndarray, trans: np.ndarray) -> np.ndarray:
    return smpl_joints_m(
        torch.as_tensor(poses, dtype=torch.float32), torch.as_tensor(betas), torch.as_tensor(trans, dtype=torch.float32)
    ).numpy()


@dataclass
class _Display:
    """What the right panel shows per output frame (T_out = max(T, last fitted + 1 + F_v)):
    poses (T_out, 24, 3), trans (T_out, 3), joints (T_out, 24, 3), predicted / visible (T_out,),
    overlay (T_out, 24, 3) sliding-forecast joints (NaN where none) or None, first_predicted."""

    poses: np.ndarray
    trans: np.ndarray
    joints: np.ndarray
    predicted: np.ndarray
    visible: np.ndarray
    overlay: np.ndarray | None
    first_predicted: int


def _display(result: VideoResult, video_fps: float) -> _Display:
    t = result.motion.num_frames
    fc = result.forecast
    # The predicted continuation at video fps, right after the last frame of the latest segment.
    tail = fc.slice(fc.predicted_from - 1)
    poses_v = resample_rotvecs(tail.poses, fc.fps, video_fps)[1:]
    trans_v = resample_linear(tail.trans, fc.fps, video_fps)[1:]
    first = int(latest_segment(result.fit)[-1]) + 1
    n_out = max(t, first + len(poses_v))
    pad = n_out - t
    poses = np.concatenate([result.motion.poses, np.zeros((pad, 24, 3), np.float32)])
    trans = np.concatenate([result.motion.trans, np.zeros((pad, 3), np.float32)])
    joints = np.concatenate([result.fit.joints_m, np.zeros((pad, 24, 3), np.float32)])
    visible = np.concatenate([result.fitted, np.zeros(pad, bool)])
    predicted = np.zeros(n_out, bool)
    span = slice(first, first + len(poses_v))
    if len(poses_v):
        poses[span], trans[span] = poses_v, trans_v
        joints[span] = _joints(poses_v, result.motion.betas, trans_v)
        predicted[span] = visible[span] = True
    overlay = None
    if len(result.sliding_pred_poses):
        # At each frame, the body the model predicted for it one horizon earlier, at the fitted hips.
        overlay = np.full_like(joints, np.nan)
        horizon_s = result.sliding_pred_poses.shape[1] / fc.fps
        target = result.sliding_from + int(round(horizon_s * video_fps))
        ok = (target < t) & result.fitted[np.minimum(target, t - 1)]
        if ok.any():
            pj = _joints(result.sliding_pred_poses[ok, -1], result.motion.betas, np.zeros((int(ok.sum()), 3)))
            shift = (joints[target[ok], 1] + joints[target[ok], 2] - pj[:, 1] - pj[:, 2]) / 2
            overlay[target[ok]] = pj + shift[:, None]
    return _Display(poses, trans, joints, predicted, visible, overlay, first)


def _right_panels(result: VideoResult, disp: _Display, cfg: VideoConfig, size: int) -> Iterator[np.ndarray]:
    """The right panels, drawn lazily while the video is written: the skeleton frame by frame, the
    mannequin by the rendering layer's threads a few frames ahead (its follow camera is planned
    over the whole clip first)."""
    if cfg.body == "skeleton":
        return panel.skeleton_panels(disp.joints, disp.predicted, disp.visible, size, disp.overlay)
    if cfg.body == "mannequin":
        from shapecast.rendering import iter_motion_frames

        shown = result.motion.replace(
            poses=disp.poses, trans=disp.trans, predicted_from=disp.first_predicted if disp.predicted.any() else None
        )
        return iter_motion_frames(shown, size=size, body="mannequin", labels=False, progress=False)
    raise InputError(f"body must be 'skeleton' or 'mannequin', got {cfg.body!r}")


def write_video(
    result: VideoResult,
    input_path: Path,
    out_path: Path,
    cfg: VideoConfig,
    stages: Stages,
    info: VideoInfo | None = None,
) -> None:
    """Input frames on the left, fitted then predicted body on the right, into ``out_path`` (.mp4);
    ``info``: the input's stream description when known (saves probing it again)."""
    import cv2
    import imageio_ffmpeg

    info = info or probe_video(input_path)
    height = min(info.height, cfg.max_height)
    height -= height % 2
    disp = _display(result, info.fps)
    n_out = len(disp.joints)
    with stages.stage("render body", n_out) as advance:
        right = _right_panels(result, disp, cfg, height)
        advance(n_out)
    right, drawing_s = timed(right)
    horizon_s = len(result.pred_poses) / result.forecast.fps
    with stages.stage("write video", n_out) as advance, atomic_path(out_path, suffix=".mp4") as tmp:
        _, frames = iter_frames(input_path)
        left_w = max(2, round(info.width * height / info.height))
        size = (left_w + height - (left_w + height) % 2, height)
        # Frames go to ffmpeg as yuv420p (OpenCV converts them in a fraction of the time ffmpeg's
        # own rgb24 conversion takes, and the pipe carries half the bytes).
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            size,
            fps=info.fps,
            quality=7,
            macro_block_size=1,
            ffmpeg_log_level="error",
            pix_fmt_in="yuv420p",
            output_params=["-preset", "ultrafast"],
        )
        writer.send(None)
        last_left = np.zeros((height, left_w, 3), np.uint8)
        try:
            for t, right_frame in enumerate(right):
                frame = next(frames, None)
                if frame is not None:
                    last_left = panel.fit_height(frame, height)
                    left = panel.label(last_left.copy(), "input", (255, 255, 255))
                else:
                    left = panel.label((last_left * 0.45).astype(np.uint8), "input ended", (255, 255, 255))
                right_frame = np.array(right_frame, np.uint8)
                if disp.predicted[t]:
                    panel.label(right_frame, f"predicted ({horizon_s:.1f} s)", panel.PREDICTED_RGB)
                elif disp.visible[t]:
                    panel.label(right_frame, "fitted" + (" + forecast for now" if disp.overlay is not None else ""))
                else:
                    panel.label(right_frame, "no person")
                writer.send(cv2.cvtColor(panel.compose(left, right_frame), cv2.COLOR_RGB2YUV_I420))
                advance()
        finally:
            writer.close()
            frames.close()
    stages.move("write video", "render body", drawing_s[0])  # lazily drawn panels count as rendering


def save_npz(result: VideoResult, path: Path, cfg: VideoConfig) -> None:
    """The fitted Motion (its usual keys) + forecast and per-frame detection arrays."""
    result.motion.save(
        path,
        pred_poses=result.pred_poses.astype(np.float32),
        pred_trans=result.forecast.trans[result.forecast.predicted_from :].astype(np.float32),
        pred_fps=np.float64(result.forecast.fps),
        detected=result.detected,
        confidence=result.confidence.astype(np.float32),
        fitted=result.fitted,
        segment=result.segment.astype(np.int32),
        landmarks_m=result.landmarks.world_m.astype(np.float32),
        landmark_visibility=result.landmarks.visibility.astype(np.float32),
        sliding_pred_poses=result.sliding_pred_poses.astype(np.float32),
        sliding_from=result.sliding_from.astype(np.int64),
        predictor=np.str_(result.predictor),
        config=np.str_(json.dumps(cfg.to_dict())),
    )
