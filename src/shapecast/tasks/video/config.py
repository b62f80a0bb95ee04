"""What the video pipeline is asked for (``VideoConfig``) and what it returns (``VideoResult``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from shapecast.data.motion import Motion
from shapecast.video.fit import FitConfig, FitResult
from shapecast.video.landmarks import Landmarks

__all__ = ["VideoConfig", "VideoResult"]


@dataclass
class VideoConfig:
    """Everything that decides the result (saved into the ``.npz`` as JSON)."""

    seconds: float = 1.0
    checkpoint: str | None = None  # None: the bundled checkpoint
    sliding: bool = False
    body: str = "skeleton"  # right panel: "skeleton" (fast) or "mannequin" (shaded mesh)
    # Also run MediaPipe on the mirrored frames and combine (combine_views): closed loop 45.9 vs 55.6 mm.
    # The second view runs on a second thread: on an idle 2-core CPU both take one view's time
    # (docs/video.md, "One view or two"); on a busy one, twice.
    mirror_view: bool = True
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
    cpu_s: dict[str, float] = field(default_factory=dict)  # per stage, this process's CPU time (all threads)
