"""Validation during training: the model's predictions of the fixed validation windows, scored by
the normalised loss and ``shapecast.evaluation.validation_scores``."""

from __future__ import annotations

import torch

from shapecast.evaluation.validation import validation_scores
from shapecast.models.base import weighted_mse
from shapecast.training.data import TrainData

__all__ = ["validate"]


@torch.no_grad()
def validate(
    model,
    data: TrainData,
    use_actions: bool,
    past: int,
    weights: torch.Tensor,
    horizons_ms: list[int],
    batch: int,
    device,
) -> dict[str, float]:
    """{"loss": normalised weighted MSE, then the validation scores} of ``model`` on
    ``data.val_windows`` (N, past + F, D), predicted ``batch`` windows at a time on ``device``."""
    was_training = model.training
    model.eval()
    preds = []
    windows, actions = data.val_windows, data.val_actions
    for i in range(0, windows.shape[0], batch):
        w = windows[i : i + batch].to(device)
        a = actions[i : i + batch].to(device) if use_actions else None
        preds.append(model(w[:, :past], w.shape[1] - past, a).float().cpu())
    model.train(was_training)
    pred, gt = torch.cat(preds), windows[:, past:]
    return {"loss": float(weighted_mse(pred, gt, weights))} | validation_scores(
        pred, gt, actions, data.rep, data.mean, data.std, data.fps, horizons_ms
    )
