"""siMLPe (Guo et al. 2023, "Back to MLP"): a DCT over time, a spatial FC, stacked blocks of
(temporal FC + LayerNorm over features + residual) without activations, a spatial FC, the inverse
DCT, and the last observed frame added. The first ``output_frames`` frames of the result are the
prediction; longer horizons are reached by feeding predictions back (as siMLPe does 10 -> 25).

Loss: mean per-joint L2 distance of the predicted values plus that of their frame-to-frame
velocities (siMLPe's position + relative loss), computed on feature triples (one joint's 3 values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from shapecast.models.base import ModelConfig, MotionModel, with_future_term
from shapecast.models.registry import register_model

__all__ = ["DCTMLPConfig", "DCTMLP", "dct_matrix", "grouped_l2"]


def dct_matrix(n: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """(n, n) orthonormal DCT-II: ``dct_matrix(n) @ x`` transforms x (n, ...) along its first axis;
    the inverse is the transpose."""
    k = torch.arange(n, dtype=torch.float64)[:, None]
    t = torch.arange(n, dtype=torch.float64)[None, :]
    m = torch.cos(math.pi * (2 * t + 1) * k / (2 * n)) * math.sqrt(2.0 / n)
    m[0] /= math.sqrt(2.0)
    return m.to(dtype)


def grouped_l2(diff: torch.Tensor, dim_weights: torch.Tensor | None = None, group: int = 3) -> torch.Tensor:
    """diff: (B, T, D) -> mean over (B, T, groups) of the L2 norm of each ``group`` of columns.

    Columns are scaled by ``dim_weights`` (D,); groups whose weights are all zero are left out of
    the mean. D not divisible by ``group`` falls back to groups of one column (absolute values).
    """
    d = diff.shape[-1]
    if d % group:
        group = 1
    if dim_weights is not None:
        diff = diff * dim_weights.to(diff)
    norms = diff.reshape(*diff.shape[:-1], d // group, group).norm(dim=-1)  # (B, T, G)
    if dim_weights is None:
        return norms.mean()
    active = (dim_weights.reshape(d // group, group) != 0).any(-1).to(norms)
    return (norms * active).sum() / (active.sum() * norms.shape[0] * norms.shape[1]).clamp_min(1)


@dataclass
class DCTMLPConfig(ModelConfig):
    output_frames: int = 10
    num_blocks: int = 48
    layer_norm: bool = True
    velocity_weight: float = 1.0
    # siMLPe initialises the temporal FCs and the output FC near zero, so training starts at zero-velocity.
    init_gain: float = 1e-8


class _Block(nn.Module):
    """x: (T, B, D) -> x + LayerNorm_D(FC_T(x)): the FC mixes frames (DCT coefficients), the
    LayerNorm normalises the D features of each coefficient (siMLPe's spatial LayerNorm)."""

    def __init__(self, frames: int, dim: int, layer_norm: bool, gain: float):
        super().__init__()
        self.fc = nn.Linear(frames, frames)
        nn.init.xavier_uniform_(self.fc.weight, gain=gain)
        nn.init.zeros_(self.fc.bias)
        self.norm = nn.LayerNorm(dim, eps=1e-5) if layer_norm else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Time-major layout: the temporal FC is one (T, T) @ (T, B*D) product with its bias fused.
        t, b, d = x.shape
        y = torch.addmm(self.fc.bias[:, None], self.fc.weight, x.reshape(t, b * d)).view(t, b, d)
        return x + self.norm(y)


@register_model("dct_mlp")
class DCTMLP(MotionModel):
    config_class = DCTMLPConfig

    def __init__(self, config: DCTMLPConfig):
        super().__init__(config)
        t, d = config.past_frames, config.input_dim
        if not 1 <= config.output_frames <= t:
            raise ValueError(f"dct_mlp output_frames must be in 1..past_frames={t}, got {config.output_frames}")
        self.register_buffer("dct", dct_matrix(t), persistent=False)
        self.fc_in = nn.Linear(d + config.num_actions, d)
        self.blocks = nn.Sequential(
            *[_Block(t, d, config.layer_norm, config.init_gain) for _ in range(config.num_blocks)]
        )
        self.fc_out = nn.Linear(d, d)
        nn.init.xavier_uniform_(self.fc_out.weight, gain=config.init_gain)
        nn.init.zeros_(self.fc_out.bias)

    @property
    def native_frames(self) -> int:
        return self.config.output_frames

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """past: (B, T_in, D) -> (B, frames, D), frames <= output_frames."""
        dct = self.dct.to(past.dtype)
        x = dct @ past  # (B, T_in, D) DCT coefficients
        one_hot = self.action_one_hot(action, past.shape[0], past)
        if one_hot is not None:
            x = torch.cat([x, one_hot[:, None].expand(-1, x.shape[1], -1)], dim=-1)
        y = self.blocks(self.fc_in(x).transpose(0, 1).contiguous()).transpose(0, 1)
        y = dct.T @ self.fc_out(y)  # back to frames
        return y[:, :frames] + past[:, -1:]

    def loss(self, past, future, action=None, dim_weights=None, future_term=None):
        pred = self(past, future.shape[1], action)
        last = self._check_past(past)[:, -1:]
        value = grouped_l2(pred - future, dim_weights)
        velocity = grouped_l2(
            torch.diff(pred, dim=1, prepend=last) - torch.diff(future, dim=1, prepend=last), dim_weights
        )
        total = value + self.config.velocity_weight * velocity
        return with_future_term(total, {"l2": value.detach(), "l2_velocity": velocity.detach()}, pred, future_term)
