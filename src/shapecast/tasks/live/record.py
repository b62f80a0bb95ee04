"""A live run's per-frame records, appended as frames are processed (``Recorder``), and their
``.npz`` (``save_live_npz``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from shapecast.fileio import atomic_path
from shapecast.tasks.live.config import LiveConfig, LiveResult
from shapecast.video.causal_fit import FrameFit
from shapecast.video.live_source import LiveFrame

__all__ = ["RECORD_FIELDS", "Recorder", "save_live_npz"]

# The per-frame records, in order: a Recorder's rows (its arrays, LiveResult's) and the .npz's keys.
RECORD_FIELDS = (
    "index",
    "t_s",
    "latency_ms",
    "detected",
    "fitted",
    "poses",
    "trans",
    "betas",
    "joints_m",
    "forecast_poses",
    "forecast_trans",
    "forecast_from_s",
)


class Recorder:
    """The per-frame records of a run, appended as frames are processed."""

    def __init__(self, horizon: int):
        self.horizon = horizon
        self.rows: dict[str, list] = {k: [] for k in RECORD_FIELDS}

    def add(
        self, frame: LiveFrame, latency_ms: float, detected: bool, fit: FrameFit, forecast, forecast_from_s: float
    ) -> None:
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
        shapes = {
            "poses": (24, 3),
            "trans": (3,),
            "betas": (10,),
            "joints_m": (24, 3),
            "forecast_poses": (self.horizon, 24, 3),
            "forecast_trans": (self.horizon, 3),
        }
        out = {}
        for k, v in self.rows.items():
            if k in shapes:
                out[k] = np.asarray(v, np.float32).reshape(-1, *shapes[k])
            else:
                out[k] = np.asarray(v, {"index": np.int64, "detected": bool, "fitted": bool}.get(k, np.float64))
        return out


def save_live_npz(result: LiveResult, path: Path, cfg: LiveConfig) -> None:
    """Every processed frame's record (``LiveResult``'s arrays, same names) plus forecast_fps, fps
    (the source's), read, dropped, end_reason, predictor and the config as JSON."""
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(
            tmp,
            **{k: getattr(result, k) for k in RECORD_FIELDS},
            forecast_fps=np.float64(result.forecast_fps),
            fps=np.float64(result.fps),
            read=np.int64(result.read),
            dropped=np.int64(result.dropped),
            end_reason=np.str_(result.end_reason),
            predictor=np.str_(result.predictor),
            config=np.str_(json.dumps(cfg.to_dict())),
        )
