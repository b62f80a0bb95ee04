"""``shapecast live``: landmarks -> causal SMPL fit -> streaming forecast, frame by frame, on a live
source (a video file played at its own frame rate, a camera, a stream URL).

Per frame the consumer can keep up with (``video.live_source`` drops the others and counts them):
MediaPipe in video mode (``FrameDetector``; with ``mirror_view`` the mirror image on a second
thread; with ``detect_ahead``, on a thread of its own for the next frame while this one is
fitted, forecast and drawn: ``_DetectAhead``), the causal fit (``StreamFit``: views combined,
labels repaired, body fitted from past frames only), the streaming forecast
(``forecast.stream.Forecaster``; inputs brought into the model's training range as ``shapecast
video`` does), then the output frame: the input beside the fitted body and, as a ghost, its
forecast ``seconds`` ahead. The latency of a frame is the time
from its arrival (the reader publishing it) to its forecast.

Outputs, written atomically when the run ends (the source ended, stalled, sent a corrupt frame, or
Ctrl-C): the MP4 (one frame per source frame: a dropped frame repeats the last one, so it plays in
real time) and an ``.npz`` beside it of every processed frame (``save_live_npz``). A source in
which no frame shows a person writes nothing and raises ``InputError`` ("no person found").
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from shapecast.body.smpl import smpl_joints_m
from shapecast.errors import InputError
from shapecast.fileio import atomic_path
from shapecast.forecast.stream import Forecaster
from shapecast.tasks.video.forecast import in_training_range, video_predictor
from shapecast.threads import torch_threads
from shapecast.video import panel
from shapecast.video.causal_fit import CausalFitConfig, FrameFit, StreamFit
from shapecast.video.landmarks import Landmarks
from shapecast.video.live_source import FrameSource, LiveFrame, open_source

__all__ = ["LiveConfig", "LiveResult", "run_live", "LivePanel"]


@dataclass
class LiveConfig:
    """Everything that decides the result (saved into the ``.npz`` as JSON). stall_timeout_s: a
    source silent this long ends the run; queue_size: frames the reader keeps for the consumer;
    realtime: pace the source by its timestamps (None: files and URLs with a duration);
    max_seconds: stop after this much of the source (None: at its end); detect_ahead: find the next
    frame's landmarks on a thread while this frame is fitted, forecast and drawn (``_DetectAhead``)."""

    seconds: float = 1.0
    checkpoint: str | None = None
    body: str = "skeleton"
    mirror_view: bool = False
    max_height: int = 480
    stall_timeout_s: float = 5.0
    queue_size: int = 1
    realtime: bool | None = None
    max_seconds: float | None = None
    detect_ahead: bool = True  # with a core free: ~45% more frames/s at the same latency (docs/live.md)
    seed: int = 0
    fit: CausalFitConfig = field(default_factory=CausalFitConfig)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class LiveResult:
    """Per processed frame (N): index (source frame), t_s, latency_ms, detected, fitted, poses
    (N, 24, 3), trans (N, 3), betas (N, 10), joints_m (N, 24, 3), forecast_poses (N, F, 24, 3) and
    forecast_trans (N, F, 3) at ``forecast_fps`` (NaN where no forecast yet), forecast_from_s (N,)
    the time the forecast continues from; read / dropped: source frames published / never
    processed; end_reason; wall_s; stage_ms: per stage (detect, fit, forecast, output) the median
    ms per processed frame, and "wait": the rest of a frame's latency (from its arrival to its
    detection, and to its fit when detected ahead); notes."""

    index: np.ndarray
    t_s: np.ndarray
    latency_ms: np.ndarray
    detected: np.ndarray
    fitted: np.ndarray
    poses: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    joints_m: np.ndarray
    forecast_poses: np.ndarray
    forecast_trans: np.ndarray
    forecast_from_s: np.ndarray
    forecast_fps: float
    fps: float
    read: int
    dropped: int
    end_reason: str
    wall_s: float
    stage_ms: dict[str, float]
    notes: list[str]
    predictor: str

    @property
    def processed(self) -> int:
        return int(self.index.shape[0])

    @property
    def frames_per_s(self) -> float:
        return self.processed / self.wall_s if self.wall_s > 0 else 0.0


class LivePanel:
    """The right-hand panel, drawn frame by frame from past frames only: the fitted body (blue) and
    its forecast's last frame (orange ghost) seen from the camera's side (``panel.SkeletonPainter``),
    following the body's smoothed centre; or, with ``body="mannequin"``, the rendering layer's
    mannequins, the fitted one blue, the forecast orange (``rendering.live.LiveRenderer``: the
    floor and camera made once, at the first body)."""

    def __init__(self, body: str, size: int, follow: float = 0.8):
        if body not in ("skeleton", "mannequin"):
            raise InputError(f"body must be 'skeleton' or 'mannequin', got {body!r}")
        self.body, self.size, self.follow = body, size, follow
        self.painter = panel.SkeletonPainter(1.95, size)  # a 1.7 m body + its head, with margin
        self.centre: np.ndarray | None = None
        self.renderer = None  # the mannequin view's LiveRenderer, made at the first body

    def draw(self, fit: FrameFit, ghost_joints_m: np.ndarray | None, ghost_poses=None, ghost_trans=None) -> np.ndarray:
        """fit: the frame's body; ghost_joints_m (24, 3) / ghost_poses (24, 3), ghost_trans (3,) of the
        forecast's last frame (None: no forecast) -> (size, size, 3) uint8."""
        if self.body == "mannequin" and fit.segment >= 0:
            return self._mannequin(fit, ghost_poses, ghost_trans)
        img = np.full((self.size, self.size, 3), panel.BACKGROUND_RGB, np.uint8)
        if fit.segment < 0:
            return panel.label(img, "no person")
        box = (fit.joints_m.max(axis=0) + fit.joints_m.min(axis=0)) / 2
        self.centre = box if self.centre is None else self.follow * self.centre + (1 - self.follow) * box
        if ghost_joints_m is not None:
            import cv2

            ghost = self.painter.draw(ghost_joints_m, self.centre, panel.PREDICTED_RGB, img.copy())
            img = cv2.addWeighted(img, 0.55, ghost, 0.45, 0.0)  # a translucent ghost
        self.painter.draw(fit.joints_m, self.centre, panel.FITTED_RGB, img)
        return img

    def _mannequin(self, fit: FrameFit, ghost_poses, ghost_trans) -> np.ndarray:
        from shapecast.rendering.live import LiveRenderer

        # The scene (floor, camera) is made at the first body and kept; the camera follows it.
        if self.renderer is None:
            self.renderer = LiveRenderer(fit.betas, self.size)
        self.renderer.betas = np.asarray(fit.betas, np.float32)
        return self.renderer.draw(fit.poses, fit.trans_m, ghost_poses, ghost_trans)


class _Writer:
    """The MP4 encoder fed from its own thread through a bounded queue (``maxsize`` frames; a full
    queue makes ``send`` wait), so that the pipe to ffmpeg does not hold up the next frame. Opened
    before the source starts: ffmpeg's start (~0.15 s) would otherwise stall the first frames."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float, maxsize: int = 8):
        import imageio_ffmpeg

        self._out = imageio_ffmpeg.write_frames(str(path), size, fps=fps, quality=7, macro_block_size=1, ffmpeg_log_level="error", output_params=["-preset", "ultrafast"])
        self._out.send(None)
        self._queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self._failed: list[BaseException] = []
        self.sent = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="shapecast-live-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            if not self._failed:
                try:
                    self._out.send(frame)
                except Exception as e:  # noqa: BLE001 - re-raised by close() in the caller's thread
                    self._failed.append(e)

    def send(self, frame: np.ndarray) -> None:
        self.sent += 1
        self._queue.put(frame)

    def __enter__(self) -> "_Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Idempotent: flushes the queue, ends ffmpeg, re-raises the encoder thread's error."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        # No frame sent: the run fails and the file is discarded; the encoder's warning is noise.
        quiet = logging.getLogger("imageio_ffmpeg")
        level = quiet.level
        quiet.setLevel(logging.ERROR if not self.sent else level)
        try:
            self._out.close()
        finally:
            quiet.setLevel(level)
        if self._failed:
            raise self._failed[0]


class _DetectAhead:
    """Landmarks found one frame ahead on a thread of their own: while the consumer fits, forecasts
    and draws frame n, the thread takes the source's newest frame and runs the detector on it.
    Queues of one each way: the thread takes a frame only once the consumer has taken the previous
    result, so a detection never waits behind another and none is made for nothing. Just in time:
    when the consumer's work on a frame takes longer than a detection, the thread waits out the
    difference (running averages of both) before taking the frame, so the frame is as fresh as
    when detected in turn and its result does not sit waiting. ``next()`` -> (frame, direct,
    mirrored, detect seconds) or None at the source's end; the thread's errors (a KeyboardInterrupt
    too) are raised there. ``close()`` stops and joins the thread."""

    SMOOTHING = 0.8  # weight of the past in the running averages

    def __init__(self, src: FrameSource, detector: "Detector", timeout_s: float):
        self._src, self._detector, self._timeout_s = src, detector, timeout_s
        self._results: queue.Queue = queue.Queue(maxsize=1)
        self._wanted = threading.Semaphore(1)  # released when the consumer takes a result
        self._stop = threading.Event()
        self._detect_s = self._consume_s = 0.0  # running averages: one detection, the consumer's work on a frame
        self._taken_at: float | None = None
        self._thread = threading.Thread(target=self._run, name="shapecast-live-detector", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            self._wanted.acquire()
            if self._stop.is_set() or self._stop.wait(max(0.0, self._consume_s - self._detect_s)):
                return
            try:
                frame = self._src.get(self._timeout_s)
                if frame is None:
                    self._results.put(None)
                    return
                t0 = time.perf_counter()
                direct, mirrored = self._detector(frame.image)
                detect_s = time.perf_counter() - t0
                self._detect_s = detect_s if not self._detect_s else self.SMOOTHING * self._detect_s + (1 - self.SMOOTHING) * detect_s
                self._results.put((frame, direct, mirrored, detect_s))
            except BaseException as e:  # noqa: BLE001 - raised again in the consumer's thread
                self._results.put(e)
                return

    def next(self) -> tuple[LiveFrame, Landmarks, Landmarks | None, float] | None:
        if self._taken_at is not None:  # the consumer's work on the frame it took last
            consume_s = time.perf_counter() - self._taken_at
            self._consume_s = consume_s if not self._consume_s else self.SMOOTHING * self._consume_s + (1 - self.SMOOTHING) * consume_s
        item = self._results.get()
        if isinstance(item, BaseException):
            raise item
        if item is not None:
            self._taken_at = time.perf_counter()
            self._wanted.release()  # the next frame's detection runs while this one is processed
        return item

    def close(self) -> None:
        self._stop.set()
        self._wanted.release()
        self._src.close()  # a wait for the next frame returns at once
        self._thread.join()


class _InOrder:
    """The same interface without a thread: each frame detected when the consumer asks for it."""

    def __init__(self, src: FrameSource, detector: "Detector", timeout_s: float):
        self._src, self._detector, self._timeout_s = src, detector, timeout_s

    def next(self) -> tuple[LiveFrame, Landmarks, Landmarks | None, float] | None:
        frame = self._src.get(self._timeout_s)
        if frame is None:
            return None
        t0 = time.perf_counter()
        direct, mirrored = self._detector(frame.image)
        return frame, direct, mirrored, time.perf_counter() - t0

    def close(self) -> None:
        pass


class _Recorder:
    """The per-frame records of a run, appended as frames are processed."""

    def __init__(self, horizon: int):
        self.horizon = horizon
        self.rows: dict[str, list] = {k: [] for k in ("index", "t_s", "latency_ms", "detected", "fitted", "poses", "trans", "betas", "joints_m",
                                                       "forecast_poses", "forecast_trans", "forecast_from_s")}  # fmt: skip

    def add(self, frame: LiveFrame, latency_ms: float, detected: bool, fit: FrameFit, forecast, forecast_from_s: float) -> None:
        r = self.rows
        r["index"].append(frame.index)
        r["t_s"].append(frame.t_s)
        r["latency_ms"].append(latency_ms)
        r["detected"].append(detected)
        r["fitted"].append(fit.fitted)
        r["poses"].append(fit.poses)
        r["trans"].append(fit.trans_m)
        r["betas"].append(fit.betas)
        r["joints_m"].append(fit.joints_m)
        if forecast is None:
            r["forecast_poses"].append(np.full((self.horizon, 24, 3), np.nan, np.float32))
            r["forecast_trans"].append(np.full((self.horizon, 3), np.nan, np.float32))
        else:
            r["forecast_poses"].append(forecast[0])
            r["forecast_trans"].append(forecast[1])
        r["forecast_from_s"].append(forecast_from_s)

    def arrays(self) -> dict[str, np.ndarray]:
        shapes = {"poses": (24, 3), "trans": (3,), "betas": (10,), "joints_m": (24, 3), "forecast_poses": (self.horizon, 24, 3), "forecast_trans": (self.horizon, 3)}
        out = {}
        for k, v in self.rows.items():
            if k in shapes:
                out[k] = np.asarray(v, np.float32).reshape(-1, *shapes[k])
            else:
                out[k] = np.asarray(v, {"index": np.int64, "detected": bool, "fitted": bool}.get(k, np.float64))
        return out


def _forecast(forecaster: Forecaster, fit: FrameFit, held: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray] | None:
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


Detector = Callable[[np.ndarray], tuple[Landmarks, Landmarks | None]]


def run_live(
    source: str | Path | FrameSource,
    out_path: str | Path,
    cfg: LiveConfig | None = None,
    detector: Detector | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> LiveResult:
    """Run the live pipeline on ``source`` (a path / device / URL, or an opened ``FrameSource``)
    until it ends, stalls, sends a corrupt frame or Ctrl-C; write ``out_path`` (.mp4) and its
    ``.npz``. ``detector``: frame -> (direct, mirrored) one-frame Landmarks (default: MediaPipe,
    ``FrameDetector``); ``on_frame(processed, dropped)`` after each frame (a progress bar)."""
    cfg = cfg or LiveConfig()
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
    torch.manual_seed(cfg.seed)
    predictor, note = video_predictor(cfg.checkpoint)
    src = source if isinstance(source, FrameSource) else open_source(source, cfg.queue_size, cfg.realtime)
    mp = None
    try:
        if detector is None:
            from shapecast.video.mediapipe_pose import FrameDetector

            mp = FrameDetector(src.width, src.height, src.fps, mirror=cfg.mirror_view)
            detector = mp.detect
        # One frame's tensors are tiny: torch's worker threads only fight MediaPipe's and the
        # decoder's for the cores (a forecast took 0.9 s instead of 10 ms with them).
        with torch_threads(1):
            result = _run(src, Path(out_path), cfg, predictor, detector, on_frame)
    finally:
        src.close()
        if mp is not None:
            mp.close()
    result.notes[:0] = [note] if note else []
    return result


def _run(src: FrameSource, out_path: Path, cfg: LiveConfig, predictor, detector: Detector, on_frame) -> LiveResult:
    horizon = max(1, int(round(cfg.seconds * predictor.fps)))
    height = min(src.height, cfg.max_height)
    height -= height % 2
    left_w = max(2, round(src.width * height / src.height))
    right = LivePanel(cfg.body, height)
    stream = StreamFit(src.width, src.height, src.fps, cfg.fit)
    forecaster = Forecaster(predictor, max_gap_s=cfg.fit.fit.max_gap_s, pad=True)
    rec = _Recorder(horizon)
    max_frames = None if cfg.max_seconds is None else max(1, int(round(cfg.max_seconds * src.fps)))
    stages: list[tuple[float, ...]] = []  # seconds per frame: detect, fit, forecast, output, wait
    end_reason = ""
    start = time.perf_counter()
    size = (left_w + height - (left_w + height) % 2, height)
    # The encoder is started before the source (the reader's clock starts at ``src``'s entry).
    with atomic_path(out_path, suffix=".mp4") as tmp, _Writer(tmp, size, src.fps) as writer, src:
        last_out, last_index = None, -1
        detections = (_DetectAhead if cfg.detect_ahead else _InOrder)(src, detector, cfg.stall_timeout_s)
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
                    rec.add(frame, latency_ms, detected, fit, forecast, forecaster.latest_time_s if forecast is not None else np.nan)
                    ghost = (None, None, None) if forecast is None else (_ghost_joints(forecast, fit.betas), forecast[0][-1], forecast[1][-1])
                    out = _compose(frame.image, right.draw(fit, *ghost), height, fit, forecast is not None, cfg.seconds)
                    if last_out is not None:
                        for _ in range(frame.index - last_index - 1):
                            writer.send(last_out)  # the frames dropped since the last one: hold it, in real time
                    writer.send(out)
                    last_out, last_index = out, frame.index
                    # wait: the rest of the latency, before and (detecting ahead) after the detection
                    stages.append((detect_s, t2 - t1, t3 - t2, time.perf_counter() - t3, latency_ms / 1000 - detect_s - (t3 - t1)))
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
        result = LiveResult(**arrays, forecast_fps=predictor.fps, fps=src.fps, read=src.read, dropped=src.read - len(arrays["index"]),
                            end_reason=end_reason, wall_s=wall_s, notes=[], predictor=repr(predictor),
                            stage_ms=dict(zip(("detect", "fit", "forecast", "output", "wait"), (1000 * np.median(stages, axis=0)).tolist())))  # fmt: skip
        save_live_npz(result, out_path.with_suffix(".npz"), cfg)
    return result


def _ghost_joints(forecast: tuple[np.ndarray, np.ndarray], betas: np.ndarray) -> np.ndarray:
    """(24, 3) world joints of the forecast's last frame."""
    poses, trans = forecast
    return smpl_joints_m(torch.as_tensor(poses[-1:]), torch.as_tensor(betas), torch.as_tensor(trans[-1:]))[0].numpy()


def _compose(image: np.ndarray, body: np.ndarray, height: int, fit: FrameFit, forecasting: bool, seconds: float) -> np.ndarray:
    left = panel.label(panel.fit_height(image, height).copy(), "live input", (255, 255, 255))
    if fit.segment >= 0:
        text = "fitted" + (f" + forecast {seconds:g} s ahead" if forecasting else "") + ("" if fit.fitted else " (held: no person)")
        panel.label(body, text)
    return np.ascontiguousarray(panel.compose(left, body))


def save_live_npz(result: LiveResult, path: Path, cfg: LiveConfig) -> None:
    """Every processed frame's record (``LiveResult``'s arrays, same names) plus forecast_fps, fps
    (the source's), read, dropped, end_reason, predictor and the config as JSON."""
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(
            tmp,
            **{k: getattr(result, k) for k in ("index", "t_s", "latency_ms", "detected", "fitted", "poses", "trans", "betas", "joints_m",
                                                "forecast_poses", "forecast_trans", "forecast_from_s")},  # fmt: skip
            forecast_fps=np.float64(result.forecast_fps), fps=np.float64(result.fps), read=np.int64(result.read),
            dropped=np.int64(result.dropped), end_reason=np.str_(result.end_reason), predictor=np.str_(result.predictor),
            config=np.str_(json.dumps(cfg.to_dict())),
        )  # fmt: skip
