"""The stochastic protocol: K sampled futures of each test window, scored for diversity and accuracy.

The protocol of DLow (Yuan & Kitani 2020, ``motion_pred/eval.py``), kept by GSPS, BeLFusion and
HumanMAC, as their code computes it:

- Human3.6M 3D joints at 50 Hz, 17 of H3.6M-32 (DLow's ``removed_joints`` are the other 15), the
  16 besides the root relative to it (``seq[:, 1:] -= seq[:, :1]``), the global rotation kept,
  metres; train S1, S5, S6, S7, S8, test S9, S11.
- Windows: 25 observed + 100 predicted frames, starting at every 25th frame of each test sequence
  (``range(0, T - 125, 25)``: DLow's ``iter_generator(step=t_his)``, its strict bound included).
- K = 50 futures per window. Per window: APD, the mean L2 distance between two of the K futures
  (each one flat vector of 100 x 48 values); ADE, the smallest over the K of the mean over frames
  of the distance of the flat 48-value poses to the ground truth; FDE, that of the last frame;
  MMADE / MMFDE, ADE / FDE against every window (the window itself included) whose last observed
  pose is within ``multimodal_threshold_m`` = 0.5 of this window's (L2 of the flat 48 values),
  averaged over those. Every metric is the mean over windows.

Positions here come from this package's FK of the exponential-map files with the root
translation zeroed (representation ``h36m_joints48``); the papers read a positions file of the
same captures (VideoPose3D's ``data_3d_h36m.npz``, from the dataset's D3 positions). Two
differences follow, both documented in docs/diverse.md: the exp-map files carry one skeleton (the
benchmark files' fixed bone lengths) where the positions file has each subject's own, and the
positions file's world axes (Z up) differ from the FK's (Y up), which no distance sees.

The protocols themselves (``DiversityProtocol``: ``diverse_h36m``, ``diverse_cmu``) are in the one
registry of ``shapecast.evaluation.protocols`` (``get_protocol(name, stochastic=True)``).

``diverse_cmu`` is this project's CMU variant for tuning: the CMU files (Li et al. 2018) packed
at 50 Hz (``--fps 50``), the 16 CMU-38 joints that stand for H3.6M's 16 (``cmu_joints48``), the
same 25 + 100 frames, K and threshold, windows every 10th frame (the CMU test split is 20 times
smaller than S9 + S11; every 25th frame would leave ~130 windows).

A model is scored through ``sample_features(past (B, T, D) raw, frames, k, seed) -> (B, k,
frames, D) raw`` (``Predictor.sample_features``); a deterministic model through ``Copies``, k
copies of its one future (APD 0). Stores of the positions' source layout (``h36m99``,
``cmu117`` at 50 Hz) are scored too: their features become the protocol's positions by FK.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from shapecast.data.representation import Representation, get_representation
from shapecast.errors import InputError
from shapecast.evaluation.evaluate import EvalData, fps_mismatch, model_label
from shapecast.evaluation.metrics import average_pairwise_distance_m, best_of_k_errors_m
from shapecast.evaluation.protocols import DiversityProtocol, Window
from shapecast.forecast.predictor import Predictor

__all__ = [
    "DIVERSITY_METRICS",
    "DiversityResult",
    "Sampler",
    "Copies",
    "diversity_windows",
    "multimodal_groups",
    "protocol_positions_m",
    "evaluate_diversity",
]

DIVERSITY_METRICS = ("apd", "ade", "fde", "mmade", "mmfde")


def protocol_positions_m(features: torch.Tensor, rep: Representation, protocol: DiversityProtocol) -> torch.Tensor:
    """(..., D) features of ``rep`` (the protocol's positions, or their source layout) -> (..., N)
    flat poses, N = 3 x 16, metres, relative to the root with the global rotation kept."""
    positions = get_representation(protocol.positions)
    if rep.name == positions.source:
        features = positions.from_source(features)
    elif rep.name != positions.name:
        raise InputError(
            f"protocol {protocol.name} scores {positions.name} (or {positions.source}) stores, not {rep.name}"
        )
    return features * positions.position_unit_m


def diversity_windows(protocol: DiversityProtocol, lengths: dict[str, int]) -> list[Window]:
    """{sequence: frames} -> the windows, sequence by sequence in the given order, each starting
    at 0, stride, 2 stride, ... < T - window_frames (DLow's bound: a sequence of exactly 125
    frames gives none)."""
    return [
        Window(name, i) for name, t in lengths.items() for i in range(0, t - protocol.window_frames, protocol.stride)
    ]


def multimodal_groups(last_poses_m: torch.Tensor, threshold_m: float) -> list[torch.Tensor]:
    """last_poses: (W, N) the last observed pose of every window -> per window the indices (1-D,
    increasing) of the windows whose last pose is closer than ``threshold_m`` (itself included)."""
    x = last_poses_m.double()
    dist = torch.cdist(x, x, compute_mode="donot_use_mm_for_euclid_dist")
    return [torch.nonzero(row < threshold_m).flatten() for row in dist]


class Sampler(Protocol):
    """What ``evaluate_diversity`` scores: a ``Predictor`` of a sampler, ``Copies`` of any predictor,
    or any object with these (``fps`` / ``representation`` None: not checked against the store)."""

    name: str
    past_frames: int
    fps: float | None
    representation: str | None

    def sample_features(self, past: torch.Tensor, frames: int, k: int, seed: int = 0) -> torch.Tensor:
        """past (B, T, D) -> (B, k, frames, D)."""


class Copies:
    """A deterministic predictor scored as a sampler: k copies of its one forecast."""

    def __init__(self, predictor: Predictor):
        self.predictor = predictor
        self.name = model_label(predictor)
        self.past_frames, self.fps, self.representation = predictor.past_frames, predictor.fps, predictor.representation

    def sample_features(self, past, frames: int, k: int, seed: int = 0, action=None) -> torch.Tensor:
        """past (B, T, D) -> (B, k, frames, D): the predictor's forecast k times (seed unused)."""
        future = torch.as_tensor(self.predictor.predict_features(past, frames))
        return future[:, None].expand(-1, k, -1, -1)


@dataclass
class DiversityResult:
    """One model under one stochastic protocol: metrics {apd, ade, fde, mmade, mmfde} in metres
    (means over ``windows`` windows), ``samples`` futures each, ``multimodal_mean`` the mean size
    of the multi-modal ground truth, ``ground_truth_apd`` the APD of the multi-modal ground truth
    itself (the spread of real futures after similar poses: mean over the windows that have more
    than one), ``seconds`` spent drawing and scoring."""

    model: str
    protocol: str
    metrics: dict[str, float]
    windows: int
    samples: int
    multimodal_mean: float
    ground_truth_apd: float = 0.0
    seconds: float = 0.0


def evaluate_diversity(
    samplers: list[Sampler],
    data: EvalData,
    protocol: DiversityProtocol,
    samples: int | None = None,
    seed: int = 0,
    batch_size: int = 32,
    device: str | torch.device = "cpu",
    progress=None,
) -> list[DiversityResult]:
    """Score every sampler (``Sampler``: a ``Predictor`` of a sampler, ``Copies`` of any predictor)
    on ``data``'s sequences under ``protocol`` with ``samples`` (default the protocol's K) futures
    per window. The batch of windows starting at window n draws with seed
    ``seed + n`` (so the numbers depend on ``batch_size`` too: keep the default 32 to compare).
    ``progress``: an optional rich Progress."""
    if abs(data.fps - protocol.fps) > 1e-6:
        raise InputError(
            f"protocol {protocol.name} is defined at {protocol.fps:g} fps, the store has {data.fps:g} fps: "
            f"pack with --fps {protocol.fps:g}",
            data.path,
        )
    k = protocol.samples if samples is None else int(samples)
    if k < 1:
        raise InputError(f"samples must be >= 1, got {k}")
    rep = data.representation
    device = torch.device(device)
    obs, fut = protocol.observed_frames, protocol.predicted_frames
    for s in samplers:
        label = model_label(s)
        if s.past_frames > obs:
            raise InputError(
                f"model {label} reads {s.past_frames} observed frames, protocol {protocol.name} gives {obs}"
            )
        if s.fps is not None and abs(s.fps - data.fps) > 1e-6:
            raise fps_mismatch(label, s.fps, data)
        if s.representation is not None and s.representation != rep.name:
            raise InputError(
                f"model {label} predicts {s.representation} features, the store holds {rep.name}", data.path
            )
    windows = diversity_windows(protocol, {s.name: s.num_frames for s in data.sequences})
    if not windows:
        raise InputError(f"protocol {protocol.name} found no window of {protocol.window_frames} frames", data.path)
    segments = torch.as_tensor(
        np.stack([data.features[w.sequence][w.start : w.start + protocol.window_frames] for w in windows])
    )
    poses = protocol_positions_m(segments.to(torch.float64), rep, protocol)  # (W, obs + fut, N)
    truth = poses[:, obs:].to(device)
    groups = multimodal_groups(poses[:, obs - 1], protocol.multimodal_threshold_m)
    spread = [float(average_pairwise_distance_m(truth[g][None])[0]) for g in groups if len(g) > 1]
    results = []
    for s in samplers:
        started = time.perf_counter()
        task = progress.add_task(f"{protocol.name}: {model_label(s)}", total=len(windows)) if progress else None
        sums = dict.fromkeys(DIVERSITY_METRICS, 0.0)
        for b0 in range(0, len(windows), batch_size):
            past = segments[b0 : b0 + batch_size, :obs].to(device)
            with torch.no_grad():
                drawn = torch.as_tensor(s.sample_features(past, fut, k, seed + b0))
            if tuple(drawn.shape) != (len(past), k, fut, rep.dim):
                raise InputError(
                    f"model {model_label(s)} drew {tuple(drawn.shape)}, expected {(len(past), k, fut, rep.dim)}"
                )
            if not torch.isfinite(drawn).all():
                raise InputError(f"model {model_label(s)} drew NaN or Inf futures")
            pred = protocol_positions_m(drawn.to(device, torch.float64), rep, protocol)  # (B, K, fut, N)
            gt = truth[b0 : b0 + len(past)]
            ade, fde = best_of_k_errors_m(pred, gt[:, None])
            sums["apd"] += float(average_pairwise_distance_m(pred).sum())
            sums["ade"] += float(ade.sum())
            sums["fde"] += float(fde.sum())
            for i in range(len(past)):
                mm_ade, mm_fde = best_of_k_errors_m(pred[i : i + 1], truth[groups[b0 + i]][None])
                sums["mmade"] += float(mm_ade.mean())
                sums["mmfde"] += float(mm_fde.mean())
            if progress:
                progress.advance(task, len(past))
        metrics = {m: v / len(windows) for m, v in sums.items()}
        results.append(
            DiversityResult(
                model_label(s),
                protocol.name,
                metrics,
                len(windows),
                k,
                float(np.mean([len(g) for g in groups])),
                float(np.mean(spread)) if spread else 0.0,
                time.perf_counter() - started,
            )
        )
    return results
