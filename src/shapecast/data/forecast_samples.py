"""Many futures of one motion in one ``.npz`` (``shapecast predict --samples K``).

The file is a forecast as ``Motion.save`` / ``SkeletonMotion.save`` write it (the observed frames
followed by the deterministic forecast, readable by every command) plus ``sample_features`` (K, F, D):
K sampled futures of the same F frames, raw features of the motion's representation, the sample
axis first; ``sample_seed`` the seed they were drawn with. Each sample as a motion is the observed
part extended by its frames (``Motion.extended``: an SMPL root keeps the observed last 0.2 s's
velocity, as every forecast does).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapecast.data.formats import read_any
from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.errors import InputError
from shapecast.fileio import read_npz

__all__ = ["SAMPLES_KEY", "save_forecast_samples", "sampled_motions", "read_forecast_samples"]

SAMPLES_KEY = "sample_features"


def save_forecast_samples(
    forecast: Motion | SkeletonMotion, futures: np.ndarray, path: str | Path, seed: int = 0
) -> None:
    """forecast: observed + deterministic forecast (``predicted_from`` set); futures: (K, F, D) raw,
    F the forecast's predicted frames -> ``path`` (.npz)."""
    futures = np.asarray(futures, np.float32)
    _check(forecast, futures, path)
    forecast.save(path, **{SAMPLES_KEY: futures, "sample_seed": np.array(int(seed))})


def sampled_motions(forecast: Motion | SkeletonMotion, futures: np.ndarray) -> list[Motion | SkeletonMotion]:
    """The K futures (K, F, D) as K motions: the forecast's observed frames, each future appended."""
    _check(forecast, np.asarray(futures), forecast.source or None)
    observed = forecast.slice(0, forecast.predicted_from)
    return [observed.extended(np.asarray(f, np.float32)) for f in futures]


def read_forecast_samples(path: str | Path) -> tuple[Motion | SkeletonMotion, list[Motion | SkeletonMotion]]:
    """A file of ``save_forecast_samples`` -> (the forecast, its K sampled motions)."""
    forecast = read_any(path)
    arrays = read_npz(path, [SAMPLES_KEY], "samples file")
    if SAMPLES_KEY not in arrays:
        raise InputError(f"no {SAMPLES_KEY} in this file: write one with shapecast predict --samples K", path)
    return forecast, sampled_motions(forecast.replace(source=str(path)), arrays[SAMPLES_KEY])


def _check(forecast, futures: np.ndarray, path) -> None:
    if forecast.predicted_from is None:
        raise InputError("the motion has no predicted frames to sample (predicted_from is not set)", path)
    shape = (forecast.num_frames - forecast.predicted_from, forecast.features.shape[1])
    if futures.ndim != 3 or futures.shape[1:] != shape or len(futures) < 1:
        raise InputError(
            f"{SAMPLES_KEY} must be (K, {shape[0]}, {shape[1]}) futures of the forecast's frames, got {futures.shape}",
            path,
        )
    if not np.isfinite(futures).all():
        raise InputError(f"{SAMPLES_KEY} holds NaN or Inf", path)
