"""The thesis's Simple Residual network (its 3.1, 4.4.3.2): a stacked GRU/LSTM over the full window,
a linear readout per frame, and the input added to the output. No encoder or decoder networks."""

from __future__ import annotations

from torch import nn

from shapecast.models.base import make_rnn
from shapecast.models.full_sequence import FullSequenceConfig, FullSequenceModel
from shapecast.models.registry import register_model


@register_model("simple_residual")
class SimpleResidual(FullSequenceModel):
    config_class = FullSequenceConfig

    def __init__(self, config: FullSequenceConfig):
        super().__init__(config)
        self.rnn = make_rnn(config.cell, self.in_size, config.hidden_size, config.num_layers, config.dropout)
        self.readout = nn.Linear(config.hidden_size, config.input_dim)

    def sequence(self, full, past, one_hot):
        """full: (B, T, D) -> (B, T, D) = full + readout(rnn(full))."""
        hidden, _ = self.rnn(self.with_action(full, one_hot))
        return full + self.readout(hidden)
