"""Encoder-Recurrent-Decoder (Fragkiadaki et al. 2015) as the thesis builds it (4.4.3.4): per frame
Linear(D, H) - LeakyReLU - Linear(H, H), a stacked GRU/LSTM, and the symmetric decoder
Linear(H, H) - LeakyReLU - Linear(H, D). ``residual`` adds the input frame to the output
(the thesis's ERD Residual, registered separately as ``erd_residual``)."""

from __future__ import annotations

from dataclasses import dataclass

from torch import nn

from shapecast.models.base import make_rnn
from shapecast.models.full_sequence import FullSequenceConfig, FullSequenceModel
from shapecast.models.registry import register_model


@dataclass
class ERDConfig(FullSequenceConfig):
    residual: bool = False
    negative_slope: float = 0.01


@register_model("erd")
class ERD(FullSequenceModel):
    config_class = ERDConfig

    def __init__(self, config: ERDConfig):
        super().__init__(config)
        h = config.hidden_size
        self.encoder = nn.Sequential(nn.Linear(self.in_size, h), nn.LeakyReLU(config.negative_slope), nn.Linear(h, h))
        self.rnn = make_rnn(config.cell, h, h, config.num_layers, config.dropout)
        self.decoder = nn.Sequential(
            nn.Linear(h, h), nn.LeakyReLU(config.negative_slope), nn.Linear(h, config.input_dim)
        )

    def sequence(self, full, past, one_hot):
        """full: (B, T, D) -> (B, T, D)."""
        hidden, _ = self.rnn(self.encoder(self.with_action(full, one_hot)))
        out = self.decoder(hidden)
        return full + out if self.config.residual else out


@dataclass
class ERDResidualConfig(ERDConfig):
    residual: bool = True


@register_model("erd_residual")
class ERDResidual(ERD):
    """The thesis's own ERD Residual (3.2, 4.4.3.5)."""

    config_class = ERDResidualConfig
