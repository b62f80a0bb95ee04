"""The trainer's validation score: the protocol metric of fixed windows, averaged over actions.

Rotation representations get the Euler error of Martinez et al. 2017 (``euler_<ms>ms``,
``euler_mean``); joint-position representations (no rotations) get MPJPE in mm over the joints the
evaluation scores (``mpjpe_mm_<ms>ms``, ``mpjpe_mm_mean``), and ``euler_mean``, the key best.pt is
chosen by, then holds ``mpjpe_mm_mean``. A horizon reads the nearest predicted frame, as the
any-fps protocols do (``horizon_frames(..., nearest=True)``); horizons past the window are left out.
"""

from __future__ import annotations

import numpy as np
import torch

from shapecast.data.representation import Representation
from shapecast.evaluation.metrics import euler_error, mpjpe_mm
from shapecast.evaluation.protocols import horizon_frames

__all__ = ["validation_scores"]


def validation_scores(
    pred: torch.Tensor,
    gt: torch.Tensor,
    actions: torch.Tensor,
    rep: Representation,
    mean: torch.Tensor,
    std: torch.Tensor,
    fps: float,
    horizons_ms: list[int],
) -> dict[str, float]:
    """pred, gt: (N, F, D) normalised predicted and true future frames; actions: (N,) action ids
    (every window one action when unlabelled); mean, std: (D,) the normalisation.
    -> {"<metric>_<ms>ms": error, "<metric>_mean": their mean, "euler_mean": ...}."""
    if rep.rotation_dims:
        metric = "euler"
        ignored = list(rep.translation_dims) + list(rep.root_orientation_dims)
        err = euler_error(pred * std + mean, gt * std + mean, rep.rotation_start, ignored)  # (N, F)
    else:
        metric = "mpjpe_mm"
        err = mpjpe_mm(rep.full_joints_m(pred * std + mean), rep.full_joints_m(gt * std + mean))  # (N, F)
    avg = torch.stack([err[actions == a].mean(0) for a in actions.unique()]).mean(0)  # (F,) mean over actions
    out = {}
    for ms in horizons_ms:
        frames = horizon_frames(ms, fps, nearest=True)
        if frames <= gt.shape[1]:
            out[f"{metric}_{ms}ms"] = float(avg[frames - 1])
    out[f"{metric}_mean"] = float(np.mean(list(out.values())))
    out.setdefault("euler_mean", out[f"{metric}_mean"])
    return out
