"""Martinez et al. 2017, "On human motion prediction using recurrent neural networks": seq2seq.

An encoder RNN reads observed frames 0..T_in-2; the decoder starts from the last observed frame and
is fed its own predictions (the paper's sampling-based loss). Each decoder step adds a linear readout
of the top hidden state to its input (residual connection: the RNN models velocities). With
``num_actions`` > 0 the action one-hot is appended to every input (the "MA" multi-action model).
``tied`` shares the RNN weights between encoder and decoder, as the paper's default architecture.
``velocity_carry`` (not in the paper) adds that fraction of the previous step to each step, a
decaying-velocity prior the network corrects; the bundled recipe uses 0.5 for motion from unseen sources.

Published: 1 GRU layer of 1024 units; the thesis re-implementation: 3 layers of 512.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from shapecast.models.base import ModelConfig, MotionModel, make_rnn
from shapecast.models.registry import register_model


@dataclass
class MartinezConfig(ModelConfig):
    cell: str = "gru"
    hidden_size: int = 1024
    num_layers: int = 1
    residual: bool = True
    # Each step also carries this fraction of the last step's velocity (1: a constant-velocity prior
    # the network corrects; 0.5: a velocity that halves every frame; 0: the paper's residual).
    velocity_carry: float = 0.0
    tied: bool = True
    dropout: float = 0.0
    # The paper initialises the linear readout in [-0.04, 0.04].
    init_scale: float = 0.04


@register_model("martinez")
class Martinez(MotionModel):
    config_class = MartinezConfig

    def __init__(self, config: MartinezConfig):
        super().__init__(config)
        if config.past_frames < 2:
            raise ValueError("martinez needs past_frames >= 2 (encoder frames + the decoder's first input)")
        in_size = config.input_dim + config.num_actions

        def make():
            return make_rnn(config.cell, in_size, config.hidden_size, config.num_layers, config.dropout)

        self.encoder = make()
        self.decoder = self.encoder if config.tied else make()
        self.readout = nn.Linear(config.hidden_size, config.input_dim)
        nn.init.uniform_(self.readout.weight, -config.init_scale, config.init_scale)
        nn.init.uniform_(self.readout.bias, -config.init_scale, config.init_scale)

    def _with_action(self, x: torch.Tensor, one_hot: torch.Tensor | None) -> torch.Tensor:
        """x: (B, T, D) -> (B, T, D + A)."""
        if one_hot is None:
            return x
        return torch.cat([x, one_hot[:, None].expand(-1, x.shape[1], -1)], dim=-1)

    def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
        """past: (B, T_in, D) -> (B, frames, D); any number of frames (the decoder just runs on)."""
        one_hot = self.action_one_hot(action, past.shape[0], past)
        _, state = self.encoder(self._with_action(past[:, :-1], one_hot))
        frame = past[:, -1:]
        velocity = past[:, -1:] - past[:, -2:-1]
        outputs = []
        for _ in range(frames):
            hidden, state = self.decoder(self._with_action(frame, one_hot), state)
            step = self.readout(hidden)
            if self.config.velocity_carry:
                step = step + self.config.velocity_carry * velocity
            new = frame + step if self.config.residual else step
            velocity, frame = new - frame, new
            outputs.append(frame)
        return torch.cat(outputs, dim=1)
