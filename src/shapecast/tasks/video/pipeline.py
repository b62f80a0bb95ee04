"""Video -> landmarks -> SMPL fit -> forecast -> side-by-side video and ``.npz``.

``run_video`` is what ``shapecast video`` calls; every stage reports to a rich progress bar and
its wall time lands in ``VideoResult.timings_s``. See docs/video.md for the choices made here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.tasks.video.config import VideoConfig, VideoResult
from shapecast.tasks.video.forecast import forecast_latest, forecast_sliding, video_predictor
from shapecast.tasks.video.output import save_npz, write_video
from shapecast.tasks.video.stages import Stages
from shapecast.threads import torch_threads
from shapecast.video.fit import fit_landmarks
from shapecast.video.frames import iter_frames
from shapecast.video.label_repair import combine_views, fix_front_back, fix_leg_swaps
from shapecast.video.mediapipe_pose import detect_landmarks, detect_landmarks_two_views
from shapecast.video.tracking import select_track

__all__ = ["run_video"]


def run_video(
    input_path: str | Path, out_path: str | Path | None, cfg: VideoConfig | None = None, progress=None
) -> VideoResult:
    """The whole pipeline. ``out_path`` (.mp4) also gets ``<stem>.npz`` beside it; None writes nothing."""
    cfg = cfg or VideoConfig()
    if not cfg.seconds > 0:
        raise InputError(f"--seconds must be > 0, got {cfg.seconds}")
    torch.manual_seed(cfg.seed)
    input_path = Path(input_path)
    stages = Stages(progress)
    predictor, note = video_predictor(cfg.checkpoint)
    notes = [note] if note else []
    info, frames = iter_frames(input_path)
    with stages.stage("landmarks (MediaPipe)", info.num_frames_estimate or None) as advance:
        if cfg.mirror_view:
            lm_all, disagreed = combine_views(
                *detect_landmarks_two_views(frames, info.width, info.height, info.fps, on_frame=advance)
            )
            if disagreed:
                notes.append(
                    f"MediaPipe read front and back differently in the frame and its mirror image in {disagreed} "
                    "frames: kept the steadier view there"
                )
        else:
            lm_all = detect_landmarks(frames, info.width, info.height, info.fps, on_frame=advance)
    if lm_all.num_frames == 0:
        raise InputError("video has no frames", input_path)
    if not lm_all.detected.any():
        raise InputError("no person found in any frame", input_path)
    lm, tracks, chosen = select_track(lm_all)
    if tracks > 1:
        kept = np.flatnonzero(lm.detected)
        notes.append(
            f"{tracks} person tracks seen (MediaPipe follows one person at a time; it changed person {tracks - 1}x): "
            f"following track {chosen} (frames {kept[0]}-{kept[-1]}), the largest and most central"
        )
    lm, flipped = fix_front_back(lm)
    lm, legs = fix_leg_swaps(lm)
    if flipped or legs:
        notes.append(f"left/right labels of MediaPipe corrected: whole body in {flipped} frames, legs in {legs}")
    with stages.stage("fit SMPL", cfg.fit.iterations) as advance, torch_threads(1):
        fit = fit_landmarks(lm, cfg.fit, on_step=lambda step, loss: advance())
    motion = Motion(
        poses=fit.poses, betas=fit.betas, trans=fit.trans_m, fps=info.fps, source=str(input_path), action="video"
    )
    n_seg = int(fit.segment.max()) + 1
    gaps = int(((~lm.detected) & fit.fitted).sum())
    if gaps:
        notes.append(f"{gaps} frames without a person inside gaps <= {cfg.fit.max_gap_s:g} s were interpolated")
    if n_seg > 1:
        notes.append(f"longer gaps split the clip into {n_seg} segments; the forecast continues the last one")
    with stages.stage("forecast", 1) as advance, torch_threads(1):
        forecast = forecast_latest(motion, fit, predictor, cfg.seconds)
        sliding, sliding_from = (np.zeros((0, 1, 24, 3)), np.zeros(0, int))
        if cfg.sliding:
            sliding, sliding_from = forecast_sliding(motion, fit, predictor, cfg.seconds)
        advance()
    result = VideoResult(
        motion=motion,
        forecast=forecast,
        pred_poses=forecast.poses[forecast.predicted_from :],
        detected=lm_all.detected & lm.detected,
        confidence=np.where(lm.detected, lm.confidence, 0.0),
        fitted=fit.fitted,
        segment=fit.segment,
        landmarks=lm,
        fit=fit,
        sliding_pred_poses=sliding,
        sliding_from=sliding_from,
        notes=notes,
        timings_s=stages.timings,
        predictor=repr(predictor),
        cpu_s=stages.cpu_s,
    )
    if out_path is not None:
        out_path = Path(out_path)
        write_video(result, input_path, out_path, cfg, stages, info)
        save_npz(result, out_path.with_suffix(".npz"), cfg)
    return result
