"""Damped-velocity baseline: the physics floor alone (``shapecast.models.floor``): the last
frame-to-frame step continued on SO(3) (positions linearly), scaled per joint and predicted frame
by step factors fitted to training motion (``forecast.predictor.damped_velocity_predictor``,
``floor.fit_steps``)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from shapecast.models.base import ModelConfig, MotionModel
from shapecast.models.registry import register_model


@dataclass
class DampedVelocityConfig(ModelConfig):
    past_frames: int = 2  # only the last two frames are used
    physics_floor: bool = True


@register_model("damped_velocity")
class DampedVelocity(MotionModel):
    config_class = DampedVelocityConfig
    trainable = False

    def __init__(self, config: DampedVelocityConfig):
        if not config.physics_floor:
            raise ValueError("damped_velocity is the physics floor: physics_floor must stay on")
        super().__init__(config)

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """past: (B, T, D) -> (B, frames, D) copies of past[:, -1]: no residual on top of the floor."""
        return past[:, -1:].expand(-1, frames, -1).clone()
