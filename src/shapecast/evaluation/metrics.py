"""Error metrics of motion prediction, as pure batched tensor functions, one value per frame.

Every function takes predictions and ground truth of the same shape and returns per-frame errors
``(B, T)``: the protocols average them over windows, and a table reads one frame (a horizon) or a
mean over frames. Feature vectors are *un-normalised* unless the name says ``normalised``.

The thesis's five metrics (its section 4.4.2.2) are these functions applied to the whole window
(observed + predicted frames) or to the predicted frames only; see ``shapecast.evaluation.evaluate``.

The stochastic protocol's metrics (DLow, Yuan & Kitani 2020, and every later paper; see
``shapecast.evaluation.diversity``) score K sampled futures of one window, not frames:
``average_pairwise_distance_m`` (APD, diversity) and ``best_of_k_errors_m`` (ADE / FDE of the
best sample, against the ground truth or against each multi-modal ground truth: MMADE / MMFDE).
A pose there is one flat vector (J x 3 metres) and a distance the L2 norm of the whole vector.
"""

from __future__ import annotations

import torch

from shapecast.geometry.rotations import rotvec_to_euler_protocol

__all__ = [
    "STD_THRESHOLD",
    "STD_FILTERS",
    "euler_features",
    "euler_error",
    "expmap_error",
    "normalised_mse",
    "mpjpe_mm",
    "kept_columns",
    "masked_l2",
    "average_pairwise_distance_m",
    "best_of_k_errors_m",
]

STD_THRESHOLD = 1e-4
"""Columns whose ground-truth std is not above this are left out of the Euler error (the protocol)."""

STD_FILTERS = ("truth", "prediction")
"""Which side's Euler std over the scored frames picks the columns of the Euler error: the ground
truth's (the protocol as benchmarks state it, the published zero-velocity rows) or the
prediction's (the published models' code: Martinez et al.'s translate.py)."""


def _column_mask(dim: int, ignored: slice | list[int] | tuple[int, ...], device) -> torch.Tensor:
    mask = torch.ones(dim, dtype=torch.bool, device=device)
    mask[ignored if isinstance(ignored, slice) else list(ignored)] = False
    return mask


def euler_features(features: torch.Tensor, rotation_start: int) -> torch.Tensor:
    """Replace every exp-map 3-tuple of a feature vector by the protocol's Euler angles.

    features: (..., D) with exp-map triples in columns ``rotation_start, rotation_start + 3, ...``
    up to D (3 for H3.6M/CMU files: columns 3..D-1, the root orientation included; 0 for smpl72).
    Columns before ``rotation_start`` (translation) are copied. The matrix is Rodrigues' of each
    triple as written (no row-vector transpose), as the published errors were computed.
    Returns (..., D) in the dtype of ``features``.
    """
    d = features.shape[-1]
    if (d - rotation_start) % 3:
        raise ValueError(f"{d - rotation_start} rotation columns from {rotation_start} are not 3-tuples")
    triples = features[..., rotation_start:].reshape(*features.shape[:-1], -1, 3)
    euler = rotvec_to_euler_protocol(triples).reshape(*features.shape[:-1], d - rotation_start)
    return torch.cat([features[..., :rotation_start], euler], dim=-1)


def kept_columns(
    gt: torch.Tensor, ignored: slice | list[int] | tuple[int, ...], threshold: float = STD_THRESHOLD
) -> torch.Tensor:
    """(B, T, D) ground truth -> (B, D) bool: columns not ignored whose std over the T frames
    (population std, as numpy's) is above ``threshold``."""
    std = gt.std(dim=-2, correction=0)
    return (std > threshold) & _column_mask(gt.shape[-1], ignored, gt.device)


def euler_error(
    pred: torch.Tensor,
    gt: torch.Tensor,
    rotation_start: int,
    ignored: slice | list[int] | tuple[int, ...],
    threshold: float = STD_THRESHOLD,
    std_filter: str = "truth",
) -> torch.Tensor:
    """Euler-angle error of the Human3.6M protocol of Martinez et al. 2017, per frame.

    pred, gt: (B, T, D) un-normalised exp-map features of B windows over the T frames to score.
    Each triple from ``rotation_start`` is turned into Euler angles; ``ignored`` columns (root
    translation and orientation: 0:6 for H3.6M, 0:3 for smpl72) are set to zero in both; of the
    rest, the columns whose Euler std over the T frames of the window exceeds ``threshold`` are
    kept, the std of the ground truth (``std_filter="truth"``) or of the prediction
    (``"prediction"``, see ``STD_FILTERS``); the error of a frame is the L2 norm over the kept
    columns. Computed in float64. Returns (B, T) radians.
    """
    if pred.shape != gt.shape or pred.ndim != 3:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} must be the same (B, T, D)")
    if std_filter not in STD_FILTERS:
        raise ValueError(f"std_filter must be one of {', '.join(STD_FILTERS)}, got {std_filter!r}")
    pred_e = euler_features(pred.double(), rotation_start)
    gt_e = euler_features(gt.double(), rotation_start)
    keep = kept_columns(gt_e if std_filter == "truth" else pred_e, ignored, threshold)  # ignored columns: never kept
    return masked_l2((pred_e - gt_e) ** 2, keep)


def masked_l2(squared_diff: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    """squared_diff: (B, T, D), keep: (B, D) bool per window -> (B, T) L2 norm over the kept columns."""
    return (squared_diff * keep[:, None, :]).sum(-1).sqrt()


def expmap_error(pred: torch.Tensor, gt: torch.Tensor, ignored: slice | list[int] | tuple[int, ...]) -> torch.Tensor:
    """(B, T, D) un-normalised features -> (B, T): L2 norm of the difference over the columns that are
    not ``ignored`` (root translation/orientation), the thesis's exp-map metric."""
    if pred.shape != gt.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and gt {tuple(gt.shape)} differ")
    mask = _column_mask(gt.shape[-1], ignored, gt.device)
    return ((pred - gt) ** 2 * mask).sum(-1).sqrt()


def normalised_mse(
    pred_normalised: torch.Tensor, gt_normalised: torch.Tensor, ignored: slice | list[int] | tuple[int, ...]
) -> torch.Tensor:
    """(B, T, D) normalised features -> (B, T): mean squared difference over the columns that are not
    ``ignored`` (the thesis's training loss, which zeroes the root orientation)."""
    if pred_normalised.shape != gt_normalised.shape:
        raise ValueError(f"pred {tuple(pred_normalised.shape)} and gt {tuple(gt_normalised.shape)} differ")
    mask = _column_mask(gt_normalised.shape[-1], ignored, gt_normalised.device)
    return ((pred_normalised - gt_normalised) ** 2 * mask).sum(-1) / mask.sum()


def mpjpe_mm(
    pred_positions_m: torch.Tensor, gt_positions_m: torch.Tensor, joints: list[int] | tuple[int, ...] | None = None
) -> torch.Tensor:
    """Mean per-joint position error. positions: (B, T, J, 3) metres -> (B, T) millimetres, the mean
    over ``joints`` (all when None) of the Euclidean distance."""
    if pred_positions_m.shape != gt_positions_m.shape or pred_positions_m.shape[-1] != 3:
        raise ValueError(
            f"positions {tuple(pred_positions_m.shape)} and {tuple(gt_positions_m.shape)} must be equal (..., J, 3)"
        )
    dist = (pred_positions_m - gt_positions_m).norm(dim=-1)
    if joints is not None:
        dist = dist[..., list(joints)]
    return dist.mean(-1) * 1000.0


def average_pairwise_distance_m(samples_m: torch.Tensor) -> torch.Tensor:
    """APD: samples (B, K, T, N) futures, N the flat pose (J x 3 metres) -> (B,) the mean over the
    K (K - 1) / 2 pairs of the L2 distance between two whole futures (T x N values); 0 for K = 1."""
    if samples_m.ndim != 4:
        raise ValueError(f"samples must be (B, K, T, N), got {tuple(samples_m.shape)}")
    b, k = samples_m.shape[:2]
    if k == 1:
        return samples_m.new_zeros(b)
    flat = samples_m.reshape(b, k, -1).double()
    gram = flat @ flat.transpose(1, 2)  # |a - b|^2 = |a|^2 + |b|^2 - 2ab, in float64: no (B, pairs, T N) difference
    norms = gram.diagonal(dim1=1, dim2=2)
    i, j = torch.triu_indices(k, k, 1, device=flat.device)
    return (norms[:, i] + norms[:, j] - 2 * gram[:, i, j]).clamp_min(0).sqrt().mean(-1).to(samples_m.dtype)


def best_of_k_errors_m(samples_m: torch.Tensor, futures_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """samples (B, K, T, N), futures (B, M, T, N): M candidate true futures per window (N the flat
    pose, J x 3 metres) -> (ADE (B, M), FDE (B, M)): for each candidate, the smallest over the K
    samples of the mean over frames of the pose distance (ADE) and of the last frame's (FDE).
    M = 1 with the ground truth: ADE / FDE; the multi-modal ground truth: the mean over its M
    is MMADE / MMFDE."""
    if (
        samples_m.ndim != 4
        or futures_m.ndim != 4
        or samples_m.shape[0] != futures_m.shape[0]
        or samples_m.shape[2:] != futures_m.shape[2:]
    ):
        raise ValueError(
            f"samples (B, K, T, N) {tuple(samples_m.shape)} and futures (B, M, T, N) {tuple(futures_m.shape)} "
            "do not match"
        )
    (b, k, t, n), m = samples_m.shape, futures_m.shape[1]
    # Per frame, every sample against every candidate: (B * T, K, M), without a (B, K, M, T, N)
    # difference; by |a|^2 + |b|^2 - 2ab (a matrix product), in float64 so that it loses nothing.
    x = samples_m.transpose(1, 2).reshape(b * t, k, n).double()
    y = futures_m.transpose(1, 2).reshape(b * t, m, n).double()
    squared = torch.baddbmm(
        x.square().sum(-1)[:, :, None] + y.square().sum(-1)[:, None, :], x, y.transpose(1, 2), alpha=-2.0
    )
    dist = squared.clamp_min(0).sqrt().view(b, t, k, m).to(samples_m.dtype)
    return dist.mean(1).amin(1), dist[:, -1].amin(1)
