"""Zero-velocity baseline: every future frame is the last observed frame (Martinez et al. 2017)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from shapecast.models.base import ModelConfig, MotionModel
from shapecast.models.registry import register_model


@dataclass
class ZeroVelocityConfig(ModelConfig):
    past_frames: int = 1  # only the last frame is used


@register_model("zero_velocity")
class ZeroVelocity(MotionModel):
    config_class = ZeroVelocityConfig
    trainable = False

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """past: (B, T, D) -> (B, frames, D) copies of past[:, -1]."""
        return past[:, -1:].expand(-1, frames, -1).clone()
