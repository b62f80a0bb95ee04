"""``shapecast live``: landmarks -> causal SMPL fit -> streaming forecast, frame by frame, on a live
source (a video file played at its own frame rate, a camera, a stream URL).

Per frame the consumer can keep up with (``video.live_source`` drops the others and counts them):
MediaPipe in video mode (``FrameDetector``; with ``mirror_view`` the mirror image on a second
thread; with ``detect_ahead``, on a thread of its own for the next frame while this one is
fitted, forecast and drawn: ``video.live_detection``), the causal fit (``StreamFit``: views combined,
labels repaired, body fitted from past frames only), the streaming forecast
(``forecast.stream.Forecaster``; inputs brought into the model's training range as ``shapecast
video`` does), then the output frame (``video.live_panel``): the input beside the fitted body and,
as a ghost, its forecast ``seconds`` ahead, sent to the MP4 encoder's thread
(``rendering.output.Mp4Writer``). The latency of a frame is the time from its arrival (the reader
publishing it) to its forecast.

Start: the causal fit's and the forecast's compiled kernels load from numba's cache (or, on a
machine's first run, compile: ~35 CPU s) on a thread while MediaPipe starts;
``on_status`` names each stage.

Outputs, written atomically when the run ends (the source ended, stalled, sent a corrupt frame, or
Ctrl-C): the MP4 (one frame per source frame: a dropped frame repeats the last one, so it plays in
real time) and an ``.npz`` beside it of every processed frame (``tasks.live.record``). A source in
which no frame shows a person writes nothing and raises ``InputError`` ("no person found").
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

from shapecast.errors import InputError
from shapecast.fileio import atomic_path
from shapecast.forecast.stream import Forecaster
from shapecast.rendering.output import Mp4Writer
from shapecast.tasks.live.config import LiveConfig, LiveResult
from shapecast.tasks.live.record import Recorder, save_live_npz
from shapecast.tasks.video.forecast import in_training_range, video_predictor
from shapecast.threads import torch_threads
from shapecast.video.causal_fit import FrameFit, StreamFit
from shapecast.video.live_detection import DetectAhead, Detector, InOrder
from shapecast.video.live_panel import LivePanel, compose_live_frame, ghost_joints
from shapecast.video.live_source import FrameSource, open_source

__all__ = ["run_live"]


def _forecast(
    forecaster: Forecaster, fit: FrameFit, held: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The forecast (poses (F, 24, 3), trans (F, 3)) after the latest frame, the held axes (72,)
    (``in_training_range``'s mask) at the fitted value; None before the first body."""
    if not forecaster.ready:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the range check's note would repeat every frame
        out = forecaster.forecast(horizon)
    poses = out.poses[out.predicted_from :].reshape(horizon, 72).copy()
    poses[:, held] = fit.poses.reshape(72)[held]
    return poses.reshape(horizon, 24, 3), out.trans[out.predicted_from :]


def run_live(
    source: str | Path | FrameSource,
    out_path: str | Path,
    cfg: LiveConfig | None = None,
    detector: Detector | None = None,
    on_frame: Callable[[int, int], None] | None = None,
    on_status: Callable[[str], None] | None = None,
) -> LiveResult:
    """Run the live pipeline on ``source`` (a path / device / URL, or an opened ``FrameSource``)
    until it ends, stalls, sends a corrupt frame or Ctrl-C; write ``out_path`` (.mp4) and its
    ``.npz``. ``detector``: frame -> (direct, mirrored) one-frame Landmarks (default: MediaPipe,
    ``FrameDetector``); ``on_frame(processed, dropped)`` after each frame (a progress bar);
    ``on_status(text)`` at each stage of the start."""
    cfg = cfg or LiveConfig()
    out_path = _checked(cfg, out_path)
    status = on_status or (lambda text: None)
    torch.manual_seed(cfg.seed)
    status("loading the model")
    predictor, note = video_predictor(cfg.checkpoint)
    src = source if isinstance(source, FrameSource) else open_source(source, cfg.queue_size, cfg.realtime)
    mp = None
    # One frame's tensors are tiny: torch's worker threads only fight MediaPipe's and the
    # decoder's for the cores (a forecast took 0.9 s instead of 10 ms with them).
    with torch_threads(1), ThreadPoolExecutor(1, thread_name_prefix="shapecast-live-kernels") as pool:
        try:
            # The kernels load (compile, on a machine's first run) on the pool's thread while
            # MediaPipe starts: much of both runs outside the GIL (LLVM, MediaPipe's graph).
            fit = pool.submit(_stream_fit, src.width, src.height, src.fps, cfg)
            forecaster = pool.submit(_warm_forecaster, predictor, cfg)
            if detector is None:
                status("starting MediaPipe")
                from shapecast.video.mediapipe_pose import FrameDetector

                mp = FrameDetector(src.width, src.height, src.fps, mirror=cfg.mirror_view)
                detector = mp.detect
            if not forecaster.done():
                status("warming the kernels (a first run compiles them)")
            result = _run(src, out_path, cfg, predictor, detector, fit.result(), forecaster.result(), on_frame)
        finally:
            src.close()
            if mp is not None:
                mp.close()
    result.notes[:0] = [note] if note else []
    return result


def _checked(cfg: LiveConfig, out_path: str | Path) -> Path:
    """``out_path`` as a Path once the config and it are valid; else InputError."""
    if not cfg.seconds > 0:
        raise InputError(f"--seconds must be > 0, got {cfg.seconds}")
    if not cfg.stall_timeout_s > 0:
        raise InputError(f"--stall-timeout must be > 0, got {cfg.stall_timeout_s}")
    if cfg.max_seconds is not None and not cfg.max_seconds > 0:
        raise InputError(f"--max-seconds must be > 0, got {cfg.max_seconds}")
    if cfg.body not in ("skeleton", "mannequin"):
        raise InputError(f"--body must be skeleton or mannequin, got {cfg.body!r}")
    if cfg.max_height < 16:
        raise InputError(f"--max-height must be >= 16, got {cfg.max_height}")
    out_path = Path(out_path)
    if out_path.suffix.lower() != ".mp4":
        raise InputError("output must be an .mp4 file", out_path)
    return out_path


def _warm_forecaster(predictor, cfg: LiveConfig) -> Forecaster:
    """A fresh Forecaster of the stream, after a throwaway one has forecast once (from the rest pose,
    inside the pose prior): a process's first forecast pays ~0.3 s of torch's lazy set-up, here on
    the kernels' thread while MediaPipe starts instead of at the first frame."""
    warm = Forecaster(predictor, max_gap_s=cfg.fit.fit.max_gap_s, pad=True)
    warm.push(np.zeros(warm.dim, np.float32), t_s=0.0)
    warm.forecast(max(1, int(round(cfg.seconds * predictor.fps))))
    return Forecaster(predictor, max_gap_s=cfg.fit.fit.max_gap_s, pad=True)


def _stream_fit(width: int, height: int, fps: float, cfg: LiveConfig) -> StreamFit:
    """The causal fit of a width x height source, its kernels (and the panel's, on a still body) warmed up."""
    ghost_joints((np.zeros((1, 24, 3), np.float32), np.zeros((1, 3), np.float32)), np.zeros(10, np.float32))
    return StreamFit(width, height, fps, cfg.fit)


def compile_kernels(cfg: LiveConfig | None = None) -> float:
    """Compile the live path's numba kernels (the causal fit's, the streaming forecast's, the
    panel's FK) into numba's cache, as a run's start does -> seconds taken. Once per machine and
    source version (~30 s on a 2-core CPU): every later start loads them in under a second."""
    cfg = cfg or LiveConfig()
    t0 = time.perf_counter()
    with torch_threads(1):
        _stream_fit(640, 480, 30.0, cfg)
        _warm_forecaster(video_predictor(cfg.checkpoint)[0], cfg)
    return time.perf_counter() - t0


def _run(
    src: FrameSource,
    out_path: Path,
    cfg: LiveConfig,
    predictor,
    detector: Detector,
    stream: StreamFit,
    forecaster: Forecaster,
    on_frame,
) -> LiveResult:
    horizon = max(1, int(round(cfg.seconds * predictor.fps)))
    height = min(src.height, cfg.max_height)
    height -= height % 2
    left_w = max(2, round(src.width * height / src.height))
    right = LivePanel(cfg.body, height)
    rec = Recorder(horizon)
    max_frames = None if cfg.max_seconds is None else max(1, int(round(cfg.max_seconds * src.fps)))
    stages: list[tuple[float, ...]] = []  # seconds per frame: detect, fit, forecast, output, wait
    end_reason = ""
    start = time.perf_counter()
    size = (left_w + height - (left_w + height) % 2, height)
    # The encoder is started before the source (the reader's clock starts at ``src``'s entry).
    with atomic_path(out_path, suffix=".mp4") as tmp, Mp4Writer(tmp, size, src.fps) as writer, src:
        last_out, last_index = None, -1
        detections = (DetectAhead if cfg.detect_ahead else InOrder)(src, detector, cfg.stall_timeout_s)
        try:
            while True:
                try:
                    item = detections.next()
                    if item is None:
                        end_reason = src.end_reason
                        break
                    frame, direct, mirrored, detect_s = item
                    t1 = time.perf_counter()
                    fit = stream.step(direct, mirrored, frame.index)
                    t2 = time.perf_counter()
                    model_input, held = in_training_range(predictor, fit.poses.reshape(72))
                    if fit.fitted:  # the model sees the body brought into its training range, as in shapecast video
                        forecaster.push(model_input, t_s=frame.t_s, trans=fit.trans_m, betas=fit.betas)
                    forecast = _forecast(forecaster, fit, held, horizon) if fit.segment >= 0 else None
                    t3 = time.perf_counter()
                    latency_ms = 1000 * (t3 - frame.arrival_s)
                    detected = bool(direct.detected[0] or (mirrored is not None and mirrored.detected[0]))
                    rec.add(
                        frame,
                        latency_ms,
                        detected,
                        fit,
                        forecast,
                        forecaster.latest_time_s if forecast is not None else np.nan,
                    )
                    ghost = (
                        (None, None, None)
                        if forecast is None
                        else (ghost_joints(forecast, fit.betas), forecast[0][-1], forecast[1][-1])
                    )
                    out = compose_live_frame(
                        frame.image, right.draw(fit, *ghost), height, fit, forecast is not None, cfg.seconds
                    )
                    if last_out is not None:
                        for _ in range(frame.index - last_index - 1):
                            writer.send(last_out)  # the frames dropped since the last one: hold it, in real time
                    writer.send(out)
                    last_out, last_index = out, frame.index
                    # wait: the rest of the latency, before and (detecting ahead) after the detection
                    stages.append(
                        (detect_s, t2 - t1, t3 - t2, time.perf_counter() - t3, latency_ms / 1000 - detect_s - (t3 - t1))
                    )
                    if on_frame is not None:
                        on_frame(len(rec.rows["index"]), src.dropped)
                    if max_frames is not None and frame.index + 1 >= max_frames:
                        end_reason = f"stopped after {cfg.max_seconds:g} s of the source"
                        break
                except KeyboardInterrupt:
                    end_reason = "interrupted (Ctrl-C)"
                    break
        finally:
            detections.close()  # before the detector's graphs are closed (run_live)
            writer.close()
        wall_s = time.perf_counter() - start
        src.close()  # stops the reader: what it still held counts as dropped
        arrays = rec.arrays()
        if not len(arrays["index"]):
            raise InputError(f"no frame processed ({end_reason})", src.name or None)
        if not arrays["detected"].any():
            raise InputError("no person found in any frame", src.name or None)
        # Dropped: read but never processed (overtaken in the queue, still queued at the end, or in
        # hand at a Ctrl-C).
        result = LiveResult(
            **arrays,
            forecast_fps=predictor.fps,
            fps=src.fps,
            read=src.read,
            dropped=src.read - len(arrays["index"]),
            end_reason=end_reason,
            wall_s=wall_s,
            notes=[],
            predictor=repr(predictor),
            stage_ms=dict(
                zip(("detect", "fit", "forecast", "output", "wait"), (1000 * np.median(stages, axis=0)).tolist())
            ),
        )
        save_live_npz(result, out_path.with_suffix(".npz"), cfg)
    return result
