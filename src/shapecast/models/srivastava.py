"""The composite LSTM of Srivastava et al. 2015 as the thesis uses it (2.4, 4.4.3.3).

An encoder RNN reads the observed frames; its final state starts two decoders: the future predictor
runs over the full window (observed frames + placeholders, as the other full-sequence networks) and
outputs every frame; the reconstructor outputs the observed frames in reverse order. It is a
conditional decoder: at step k it reads the reversed frame k-1 (zeros at k = 0), so reconstruction
is not a copy of its input. The training loss is the sum of both decoders' losses.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from shapecast.models.base import make_rnn, weighted_mse
from shapecast.models.full_sequence import FullSequenceConfig, FullSequenceModel
from shapecast.models.registry import register_model


@dataclass
class SrivastavaConfig(FullSequenceConfig):
    cell: str = "lstm"
    residual: bool = False
    reconstruction_weight: float = 1.0


@register_model("srivastava")
class Srivastava(FullSequenceModel):
    config_class = SrivastavaConfig

    def __init__(self, config: SrivastavaConfig):
        super().__init__(config)

        def make():
            return make_rnn(config.cell, self.in_size, config.hidden_size, config.num_layers, config.dropout)

        self.encoder, self.predictor, self.reconstructor = make(), make(), make()
        self.predict_out = nn.Linear(config.hidden_size, config.input_dim)
        self.reconstruct_out = nn.Linear(config.hidden_size, config.input_dim)

    def _encode(self, past, one_hot):
        _, state = self.encoder(self.with_action(past, one_hot))
        return state

    def sequence(self, full, past, one_hot):
        """full: (B, T, D) -> (B, T, D), the future predictor's output."""
        hidden, _ = self.predictor(self.with_action(full, one_hot), self._encode(past, one_hot))
        out = self.predict_out(hidden)
        return full + out if self.config.residual else out

    def reconstruct(self, past: torch.Tensor, one_hot, state=None) -> torch.Tensor:
        """past: (B, T_in, D) -> (B, T_in, D) reconstruction of past reversed in time."""
        state = self._encode(past, one_hot) if state is None else state
        reversed_past = past.flip(1)
        shifted = torch.cat([torch.zeros_like(reversed_past[:, :1]), reversed_past[:, :-1]], dim=1)
        hidden, _ = self.reconstructor(self.with_action(shifted, one_hot), state)
        return self.reconstruct_out(hidden)

    def loss(self, past, future, action=None, dim_weights=None, future_term=None):
        past = self._check_past(past)
        predict_loss, terms = super().loss(past, future, action, dim_weights, future_term)
        one_hot = self.action_one_hot(action, past.shape[0], past)
        seen = self.relative(past)
        recon = weighted_mse(self.reconstruct(seen, one_hot), seen.flip(1), dim_weights)
        total = predict_loss + self.config.reconstruction_weight * recon
        return total, {**terms, "mse_reconstruction": recon.detach()}
