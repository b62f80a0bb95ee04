"""What decides a live run (``LiveConfig``) and what it gives (``LiveResult``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from shapecast.video.causal_fit import CausalFitConfig

__all__ = ["LiveConfig", "LiveResult"]


@dataclass
class LiveConfig:
    """Everything that decides the result (saved into the ``.npz`` as JSON). stall_timeout_s: a
    source silent this long ends the run; queue_size: frames the reader keeps for the consumer;
    realtime: pace the source by its timestamps (None: files and URLs with a duration);
    max_seconds: stop after this much of the source (None: at its end); detect_ahead: find the next
    frame's landmarks on a thread while this frame is fitted, forecast and drawn
    (``video.live_detection.DetectAhead``)."""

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
