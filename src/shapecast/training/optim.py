"""The optimiser and the learning-rate schedules of a training config."""

from __future__ import annotations

import torch
from torch import nn

from shapecast.errors import InputError

__all__ = ["lr_factor", "build_optimizer"]


def lr_factor(schedule, iterations: int):
    """-> f(step) multiplying the base lr after ``step`` completed optimiser steps."""
    kind = schedule.kind
    if kind == "constant":
        return lambda step: 1.0
    if kind == "constant_then_linear":
        decay = max(iterations - schedule.constant_steps, 1)
        return lambda step: (
            1.0 if step < schedule.constant_steps else max(0.0, 1.0 - (step - schedule.constant_steps) / decay)
        )
    if kind == "step":
        return lambda step: schedule.gamma ** (step // schedule.step_every)
    if kind == "piecewise":
        if len(schedule.milestones) != len(schedule.factors):
            raise InputError("schedule.milestones and schedule.factors must have the same length")
        pairs = sorted(zip(schedule.milestones, schedule.factors))
        return lambda step: next((f for m, f in reversed(pairs) if step >= m), 1.0)
    raise InputError(f"unknown schedule.kind {kind!r} (constant, constant_then_linear, step, piecewise)")


def build_optimizer(model: nn.Module, optim) -> torch.optim.Optimizer:
    """The ``optim`` section's optimiser over the model's trainable parameters."""
    params = [p for p in model.parameters() if p.requires_grad]
    name = optim.optimizer.lower()
    if name == "adam":
        return torch.optim.Adam(params, lr=optim.lr, betas=tuple(optim.betas), weight_decay=optim.weight_decay)
    if name == "adamw":
        return torch.optim.AdamW(params, lr=optim.lr, betas=tuple(optim.betas), weight_decay=optim.weight_decay)
    if name == "sgd":
        return torch.optim.SGD(params, lr=optim.lr, momentum=optim.momentum, weight_decay=optim.weight_decay)
    raise InputError(f"unknown optim.optimizer {optim.optimizer!r} (adam, adamw, sgd)")
