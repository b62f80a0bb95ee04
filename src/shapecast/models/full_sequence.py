"""Shared machinery of the thesis's full-sequence networks (simple_residual, erd, erd_residual,
srivastava): they read the whole window, observed frames followed by placeholder future frames
(thesis 4.4.1: "hidden" = zeros, "repeated" = the last observed frame), and output a frame for every
input frame. The thesis's loss covers the whole output sequence, observed part included.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from shapecast.models.base import ModelConfig, MotionModel, weighted_mse, with_future_term

__all__ = ["INPUT_TYPES", "make_full_input", "FullSequenceConfig", "FullSequenceModel"]

INPUT_TYPES = ("hidden", "repeated")


def make_full_input(past: torch.Tensor, frames: int, input_type: str = "repeated") -> torch.Tensor:
    """past: (B, T_in, D) -> (B, T_in + frames, D) with the ``frames`` future slots filled.

    ``hidden``: zeros (in normalised space: the mean pose); ``repeated``: the last observed frame.
    """
    if frames < 0:
        raise ValueError("frames must be >= 0")
    if input_type == "hidden":
        fill = past.new_zeros(*past.shape[:-2], frames, past.shape[-1])
    elif input_type == "repeated":
        fill = past[..., -1:, :].expand(*past.shape[:-2], frames, past.shape[-1])
    else:
        raise ValueError(f"input_type must be one of {INPUT_TYPES}, got {input_type!r}")
    return torch.cat([past, fill], dim=-2)


@dataclass
class FullSequenceConfig(ModelConfig):
    """future_frames: the horizon one pass covers (the training window's future); longer
    predictions roll out in chunks of this length. loss_on_observed: the thesis's loss over the
    whole sequence (True) or only over the predicted frames (False)."""

    cell: str = "gru"
    hidden_size: int = 512
    num_layers: int = 3
    input_type: str = "repeated"
    future_frames: int = 49
    loss_on_observed: bool = True
    dropout: float = 0.0

    def __post_init__(self):
        if self.input_type not in INPUT_TYPES:
            raise ValueError(f"input_type must be one of {INPUT_TYPES}, got {self.input_type!r}")


class FullSequenceModel(MotionModel):
    """Subclasses implement ``sequence(full, past, one_hot) -> (B, T_in + frames, D)``."""

    config_class = FullSequenceConfig

    @property
    def native_frames(self) -> int:
        return self.config.future_frames

    @property
    def in_size(self) -> int:
        return self.config.input_dim + self.config.num_actions

    def with_action(self, x: torch.Tensor, one_hot: torch.Tensor | None) -> torch.Tensor:
        """x: (B, T, D) -> (B, T, D + A)."""
        if one_hot is None:
            return x
        return torch.cat([x, one_hot[:, None].expand(-1, x.shape[1], -1)], dim=-1)

    def sequence(self, full: torch.Tensor, past: torch.Tensor, one_hot: torch.Tensor | None) -> torch.Tensor:
        raise NotImplementedError

    def full_output(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """past: (B, T_in, D) -> (B, T_in + frames, D), the network's output for the whole window."""
        one_hot = self.action_one_hot(action, past.shape[0], past)
        return self.sequence(make_full_input(past, frames, self.config.input_type), past, one_hot)

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        return self.full_output(past, frames, action)[:, -frames:]

    def loss(self, past, future, action=None, dim_weights=None, future_term=None):
        past = self._check_past(past)
        frames = future.shape[1]
        if frames > self.native_frames or not self.config.loss_on_observed:
            return super().loss(past, future, action, dim_weights, future_term)
        out = self.full_output(self.relative(past), frames, action)
        floor = self.floor_increments(past, frames)
        if floor is not None:  # as forward: the floor under the predicted frames
            out = torch.cat([out[:, :-frames], out[:, -frames:] + floor], dim=1)
        target = torch.cat([past, future], dim=1)
        if self.config.relative_input:  # the network's window is relative to the last observed frame
            target = target - past[:, -1:]
        total = weighted_mse(out, target, dim_weights)
        pred = out[:, -frames:] + past[:, -1:] if self.config.relative_input else out[:, -frames:]
        terms = {"mse": total.detach(), "mse_future": weighted_mse(pred, future, dim_weights).detach()}
        return with_future_term(total, terms, pred, future_term)
