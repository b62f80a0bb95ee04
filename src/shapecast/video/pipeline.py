"""Video -> landmarks -> SMPL fit -> forecast -> side-by-side video and ``.npz``.

``run_video`` is what ``shapecast video`` calls; every stage reports to a rich progress bar and
its wall time lands in ``VideoResult.timings_s``. See docs/video.md for the choices made here.
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

from shapecast.body.smpl import smpl_joints_m
from shapecast.data.motion import Motion
from shapecast.data.resample import resample_linear, resample_motion, resample_rotvecs
from shapecast.errors import InputError
from shapecast.fileio import atomic_path
from shapecast.video import panel
from shapecast.video.fit import FitConfig, FitResult, fit_landmarks
from shapecast.video.frames import iter_frames, probe_video
from shapecast.video.landmarks import (
    Landmarks,
    combine_views,
    detect_landmarks,
    detect_landmarks_two_views,
    fix_front_back,
    fix_leg_swaps,
    select_track,
)


@dataclass
class VideoConfig:
    """Everything that decides the result (saved into the ``.npz`` as JSON)."""

    seconds: float = 1.0
    checkpoint: str | None = None  # None: the bundled checkpoint
    sliding: bool = False
    body: str = "skeleton"  # right panel: "skeleton" (fast) or "mannequin" (shaded mesh)
    mirror_view: bool = True  # also run MediaPipe on the mirrored frames and combine (combine_views)
    max_height: int = 720  # output video height cap (pixels)
    seed: int = 0
    fit: FitConfig = field(default_factory=FitConfig)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class VideoResult:
    """motion: the fitted Motion at the video's fps (T frames); forecast: observed window + prediction
    at the model's fps (``predicted_from`` set); pred_poses (F, 24, 3); detected, confidence, fitted,
    segment: (T,) per input frame; sliding_pred_poses (N, F, 24, 3) and sliding_from (N,) video frame
    index after which each sliding forecast starts (empty unless ``sliding``); notes for the user."""

    motion: Motion
    forecast: Motion
    pred_poses: np.ndarray
    detected: np.ndarray
    confidence: np.ndarray
    fitted: np.ndarray
    segment: np.ndarray
    landmarks: Landmarks
    fit: FitResult
    sliding_pred_poses: np.ndarray
    sliding_from: np.ndarray
    notes: list[str]
    timings_s: dict[str, float]
    predictor: str


def load_predictor(checkpoint: str | None):
    """(Predictor, note): the checkpoint given, else the bundled one, else the zero-velocity baseline."""
    from shapecast.training.predictor import Predictor

    if checkpoint is not None:
        return Predictor.load(checkpoint, device="cpu"), ""
    try:
        return Predictor.load(None, device="cpu"), ""
    except InputError:
        note = "no bundled checkpoint in this install: forecasting with the zero-velocity baseline"
        return Predictor.from_model("zero_velocity", fps=25.0, past_frames=10), note


class _Stages:
    """One rich progress bar per stage (or silent), with wall times."""

    def __init__(self, progress):
        self.progress = progress
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str, total: int | None):
        task = self.progress.add_task(name, total=total) if self.progress is not None else None
        start = time.perf_counter()
        done = [0]

        def advance(n: int = 1):
            done[0] += n
            if task is not None:
                self.progress.advance(task, n)

        try:
            yield advance
        finally:
            self.timings[name] = time.perf_counter() - start
            if task is not None:  # the container's frame count is an estimate: end the bar full
                final = max(done[0], 1)
                self.progress.update(task, total=final, completed=final)

    def move(self, source: str, target: str, seconds: float) -> None:
        """Attribute ``seconds`` measured inside stage ``source`` to stage ``target``."""
        self.timings[source] -= seconds
        self.timings[target] = self.timings.get(target, 0.0) + seconds


def _pad_front(motion: Motion, frames: int) -> Motion:
    if motion.num_frames >= frames:
        return motion
    k = frames - motion.num_frames
    return motion.replace(
        poses=np.concatenate([np.repeat(motion.poses[:1], k, 0), motion.poses]),
        trans=np.concatenate([np.repeat(motion.trans[:1], k, 0), motion.trans]),
    )


def _latest_segment(fit: FitResult) -> np.ndarray:
    last = fit.segment.max()
    return np.flatnonzero(fit.segment == last)


# The training data keep some joint axes almost still (retargeted CMU: elbow twist, the knees'
# side axes, the hands); a fitted body moves them a little, which after normalisation by a tiny
# std is far outside anything the model saw. Such axes are held at the fitted value, and every
# other input is clipped to the training range, before the model sees it.
HELD_BELOW_STD = 0.01
CLIP_AT_STD = 5.0


def _in_range(predictor, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """features (..., D) -> the model's input (..., D) and the (D,) mask of held axes."""
    mean, std = predictor.mean.cpu().numpy(), predictor.std.cpu().numpy()
    held = std < HELD_BELOW_STD
    x = np.clip(features, mean - CLIP_AT_STD * std, mean + CLIP_AT_STD * std)
    x[..., held] = mean[held]
    return x.astype(np.float32), held


def forecast_latest(motion: Motion, fit: FitResult, predictor, seconds: float) -> Motion:
    """Observed window of the latest segment + ``seconds`` of prediction, at the model's fps."""
    idx = _latest_segment(fit)
    seg = resample_motion(motion.slice(int(idx[0]), int(idx[-1]) + 1), predictor.fps)
    frames = max(1, int(round(seconds * predictor.fps)))
    window = _pad_front(seg.slice(max(0, seg.num_frames - predictor.past_frames)), predictor.past_frames)
    t = window.num_frames
    x, held = _in_range(predictor, window.poses.reshape(t, 72))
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
            x, held = _in_range(predictor, chunk)
            pred = predictor.predict_features(x, frames)
            pred[..., held] = chunk[:, -1:, held]
            out.append(pred)
        starts.append(idx[0] + np.round(np.arange(seg.num_frames) * motion.fps / predictor.fps).astype(int))
    return np.concatenate(out).reshape(-1, frames, 24, 3), np.concatenate(starts)


def _joints(poses: np.ndarray, betas: np.ndarray, trans: np.ndarray) -> np.ndarray:
    return smpl_joints_m(torch.as_tensor(poses, dtype=torch.float32), torch.as_tensor(betas), torch.as_tensor(trans, dtype=torch.float32)).numpy()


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
    first = int(_latest_segment(result.fit)[-1]) + 1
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
    """The skeleton panels are drawn lazily, frame by frame; the mannequin is rendered at once (its
    follow camera needs the whole clip), so it holds (T, size, size, 3) in memory."""
    if cfg.body == "skeleton":
        return panel.skeleton_panels(disp.joints, disp.predicted, disp.visible, size, disp.overlay)
    if cfg.body == "mannequin":
        from shapecast.rendering import render_frames

        shown = result.motion.replace(poses=disp.poses, trans=disp.trans, predicted_from=disp.first_predicted if disp.predicted.any() else None)
        return iter(render_frames(shown, None, size=size, body="mannequin", labels=False, progress=False))
    raise InputError(f"body must be 'skeleton' or 'mannequin', got {cfg.body!r}")


def write_video(result: VideoResult, input_path: Path, out_path: Path, cfg: VideoConfig, stages: _Stages) -> None:
    """Input frames on the left, fitted then predicted body on the right, into ``out_path`` (.mp4)."""
    import imageio_ffmpeg

    info = probe_video(input_path)
    height = min(info.height, cfg.max_height)
    height -= height % 2
    disp = _display(result, info.fps)
    n_out = len(disp.joints)
    with stages.stage("render body", n_out) as advance:
        right = _right_panels(result, disp, cfg, height)
        advance(n_out)
    right, drawing_s = _timed(right)
    horizon_s = len(result.pred_poses) / result.forecast.fps
    with stages.stage("write video", n_out) as advance, atomic_path(out_path, suffix=".mp4") as tmp:
        _, frames = iter_frames(input_path)
        left_w = max(2, round(info.width * height / info.height))
        size = (left_w + height - (left_w + height) % 2, height)
        writer = imageio_ffmpeg.write_frames(str(tmp), size, fps=info.fps, quality=7, macro_block_size=1, ffmpeg_log_level="error", output_params=["-preset", "ultrafast"])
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
                writer.send(np.ascontiguousarray(panel.compose(left, right_frame)))
                advance()
        finally:
            writer.close()
            frames.close()
    stages.move("write video", "render body", drawing_s[0])  # lazily drawn panels count as rendering


def _timed(frames: Iterator[np.ndarray]) -> tuple[Iterator[np.ndarray], list[float]]:
    """Wrap an iterator; the returned list's one item accumulates the seconds spent inside it."""
    spent = [0.0]

    def gen():
        while True:
            start = time.perf_counter()
            try:
                item = next(frames)
            except StopIteration:
                return
            finally:
                spent[0] += time.perf_counter() - start
            yield item

    return gen(), spent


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


def run_video(input_path: str | Path, out_path: str | Path | None, cfg: VideoConfig | None = None, progress=None) -> VideoResult:
    """The whole pipeline. ``out_path`` (.mp4) also gets ``<stem>.npz`` beside it; None writes nothing."""
    cfg = cfg or VideoConfig()
    if not cfg.seconds > 0:
        raise InputError(f"--seconds must be > 0, got {cfg.seconds}")
    torch.manual_seed(cfg.seed)
    input_path = Path(input_path)
    stages = _Stages(progress)
    predictor, note = load_predictor(cfg.checkpoint)
    notes = [note] if note else []
    info, frames = iter_frames(input_path)
    with stages.stage("landmarks (MediaPipe)", info.num_frames_estimate or None) as advance:
        if cfg.mirror_view:
            lm_all, disagreed = combine_views(*detect_landmarks_two_views(frames, info.width, info.height, info.fps, on_frame=advance))
            if disagreed:
                notes.append(f"MediaPipe read front and back differently in the frame and its mirror image in {disagreed} frames: kept the steadier view there")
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
    with stages.stage("fit SMPL", cfg.fit.iterations) as advance:
        fit = fit_landmarks(lm, cfg.fit, on_step=lambda step, loss: advance())
    motion = Motion(poses=fit.poses, betas=fit.betas, trans=fit.trans_m, fps=info.fps, source=str(input_path), action="video")
    n_seg = int(fit.segment.max()) + 1
    gaps = int(((~lm.detected) & fit.fitted).sum())
    if gaps:
        notes.append(f"{gaps} frames without a person inside gaps <= {cfg.fit.max_gap_s:g} s were interpolated")
    if n_seg > 1:
        notes.append(f"longer gaps split the clip into {n_seg} segments; the forecast continues the last one")
    with stages.stage("forecast", 1) as advance:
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
    )
    if out_path is not None:
        out_path = Path(out_path)
        write_video(result, input_path, out_path, cfg, stages)
        save_npz(result, out_path.with_suffix(".npz"), cfg)
    return result


def progress_bar(console=None):
    """The rich progress bar ``shapecast video`` shows (one line per stage)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(
        TextColumn("{task.description:<22}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
    )


__all__ = ["VideoConfig", "VideoResult", "run_video", "progress_bar", "load_predictor", "forecast_latest", "forecast_sliding"]
