"""Position-aware training: loss terms on joint positions, through differentiable forward kinematics.

The protocols score joint positions (MPJPE) while rotation models are trained on angles, and an
angle error costs more or less position error depending on where in the chain it sits (a hip error
moves the whole leg, a wrist error only the hand). ``PositionTerm`` un-normalises a model's
predicted frames, zeroes the global rotation and translation as the protocols do, runs FK of the
representation's skeleton (H3.6M-32 for h36m99, CMU-38 for cmu117, SMPL-24 with each window's betas
for smpl72) and returns the mean per-joint distance to the ground truth's joints plus that of their
frame-to-frame velocities, both in metres, weighted by ``loss.position_weight`` and
``loss.position_velocity_weight``. ``loss_dim_weights`` picks the feature columns of the loss;
``LossModule`` routes it all through one ``forward`` for DistributedDataParallel.
"""

from __future__ import annotations

import torch
from torch import nn

from shapecast.data.representation import Representation
from shapecast.models.base import MotionModel

__all__ = ["PositionTerm", "LossModule", "loss_dim_weights"]


class PositionTerm(nn.Module):
    """Joint-position and joint-velocity loss of normalised predictions.

    rep: the store's representation (with rotations); mean, std: (D,) the normalisation the model
    reads; position_weight / velocity_weight: the terms' weights (0 leaves a term out);
    early_frames_power p: predicted frame k (1-based) weighs k^-p, the weights' mean 1 (0: all alike).
    """

    def __init__(
        self,
        rep: Representation,
        mean: torch.Tensor,
        std: torch.Tensor,
        position_weight: float,
        velocity_weight: float,
        early_frames_power: float = 0.0,
    ):
        super().__init__()
        if not rep.rotation_dims:
            raise ValueError(f"{rep.name} has no rotations: joint positions are its features already")
        self.rep = rep
        self.position_weight = float(position_weight)
        self.velocity_weight = float(velocity_weight)
        self.early_frames_power = float(early_frames_power)
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32).clone(), persistent=False)
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32).clone(), persistent=False)

    @property
    def active(self) -> bool:
        return self.position_weight > 0 or self.velocity_weight > 0

    def joints_m(self, normalised: torch.Tensor, betas: torch.Tensor | None = None) -> torch.Tensor:
        """normalised: (B, T, D) -> (B, T, J, 3) metres, global rotation and translation zeroed;
        betas: (B, 10) one shape per window (smpl72; None = mean shape)."""
        features = normalised * self.std.to(normalised) + self.mean.to(normalised)
        features = self.rep.zero_root(features, translation=True)
        return self.rep.joints_m(features, betas=betas)

    def forward(
        self, pred: torch.Tensor, future: torch.Tensor, last: torch.Tensor, betas: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """pred, future: (B, T_out, D) normalised; last: (B, 1, D) the last observed frame (the
        first velocity is taken from it); betas: (B, 10) or None -> (weighted loss, {term: metres})."""
        with torch.no_grad():
            truth = self.joints_m(torch.cat([last, future], dim=1), betas)  # (B, 1 + T_out, J, 3)
        guess = torch.cat([truth[:, :1], self.joints_m(pred, betas)], dim=1)
        position = self._frame_mean((guess[:, 1:] - truth[:, 1:]).norm(dim=-1))
        velocity = self._frame_mean((guess.diff(dim=1) - truth.diff(dim=1)).norm(dim=-1))
        total = self.position_weight * position + self.velocity_weight * velocity
        return total, {"position_m": position.detach(), "position_velocity_m": velocity.detach()}

    def _frame_mean(self, distance_m: torch.Tensor) -> torch.Tensor:
        """distance_m: (B, T_out, J) -> scalar; the zero-velocity error grows with the horizon, so
        without weights the long frames set the gradient and the first, nearly physical ones are
        matched loosely."""
        if not self.early_frames_power:
            return distance_m.mean()
        k = torch.arange(1, distance_m.shape[1] + 1, device=distance_m.device, dtype=distance_m.dtype)
        weights = k.pow(-self.early_frames_power)
        weights = weights / weights.mean()
        return (distance_m.mean(dim=(0, 2)) * weights).mean()


def loss_dim_weights(representation, constant_dims: torch.Tensor, loss_config) -> torch.Tensor:
    """(D,) 1 for columns in the loss, 0 for those the config leaves out."""
    w = torch.ones(representation.dim)
    if loss_config.zero_root_orientation:
        w[list(representation.root_orientation_dims)] = 0
    if loss_config.zero_translation and representation.translation_dims:
        w[list(representation.translation_dims)] = 0
    if loss_config.ignore_constant_dims:
        w[constant_dims] = 0
    return w


class LossModule(nn.Module):
    """Routes ``model.loss`` (with the position terms, when on) through ``forward`` so
    DistributedDataParallel sees the computation."""

    def __init__(self, model: MotionModel, positions: PositionTerm | None):
        super().__init__()
        self.model = model
        self.positions = positions

    def forward(self, past, future, action, dim_weights, betas):
        term = None
        if self.positions is not None:

            def term(pred):
                # FK multiplies ~24 rotations down each chain: in float32 even under bf16 autocast.
                with torch.autocast(pred.device.type, enabled=False):
                    return self.positions(pred.float(), future.float(), past[:, -1:].float(), betas)

        loss, terms = self.model.loss(past, future, action, dim_weights, term)
        return loss.float(), terms
