"""Constant-velocity baseline: extrapolate the last observed per-frame change of every feature."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from shapecast.models.base import ModelConfig, MotionModel
from shapecast.models.registry import register_model


@dataclass
class ConstantVelocityConfig(ModelConfig):
    past_frames: int = 2  # only the last two frames are used


@register_model("constant_velocity")
class ConstantVelocity(MotionModel):
    config_class = ConstantVelocityConfig
    trainable = False

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """past: (B, T >= 2, D) -> (B, frames, D): last + k * (last - previous), k = 1..frames."""
        last = past[:, -1:]
        velocity = last - past[:, -2:-1]
        k = torch.arange(1, frames + 1, device=past.device, dtype=past.dtype).view(1, -1, 1)
        return last + k * velocity
