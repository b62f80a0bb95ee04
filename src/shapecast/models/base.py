"""The one interface every motion model implements.

A model maps observed frames to future frames on *normalised* features (the store's mean/std):
``forward(past: (B, T_in, D), frames) -> (B, frames, D)``. Models with a fixed native output length
(``native_frames``) roll out autoregressively: predict a chunk, append it to the context, predict
again from the last ``past_frames`` frames, until ``frames`` are produced. ``loss`` returns the
training objective; the default is the weighted mean squared error on the predicted frames. Every
``loss`` also takes ``future_term``, a callable the trainer passes to add terms computed on the
predicted frames (joint positions by forward kinematics: ``shapecast.training.objective``), so any
model can be trained on them without a second forward pass.

Every model can stand on the physics floor (``physics_floor``, ``shapecast.models.floor``): its
forecast is then a damped-velocity extrapolation of the last observed frames plus what the network
predicts on top of zero-velocity (its forecast minus the last frame it was given).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import torch
from torch import nn

from shapecast.models.floor import PhysicsFloor

__all__ = ["ModelConfig", "MotionModel", "FutureTerm", "weighted_mse", "with_future_term", "make_rnn"]

FutureTerm = Callable[[torch.Tensor], tuple[torch.Tensor, dict[str, torch.Tensor]]]
"""pred: (B, T_out, D) normalised predicted frames -> (scalar loss term, {name: detached scalar})."""


@dataclass
class ModelConfig:
    """Settings every model has. Plain types only: the dataclass is stored in checkpoints as a dict.

    input_dim: D, the feature dimension of the store's representation (72, 99, 117, ...).
    past_frames: T_in, observed frames the model reads (longer inputs are cropped to the last T_in).
    num_actions: size of the action one-hot (0: the model ignores actions).
    relative_input: the model reads its observed frames, and writes its forecast, relative to the
    last observed frame: it sees motion, not posture, so an unfamiliar posture (another subject,
    rig or source) cannot throw its first steps (``forward``; losses over the observed frames of the
    full-sequence models see the same relative frames).
    physics_floor: the forecast is the damped-velocity extrapolation of the last observed frames
    (``shapecast.models.floor``, in ``representation``'s geometry) plus the network's forecast's
    change from the last frame it was given; its step factors per joint and predicted frame for
    the first ``floor_frames`` frames (later frames take the last one's), fitted to the training
    data by the trainer and learned with the network. Off in checkpoints from before it.
    representation: the store's feature layout (``shapecast.data.representation``; the trainer
    fills it in); needed by the physics floor.
    """

    input_dim: int = 72
    past_frames: int = 50
    num_actions: int = 0
    relative_input: bool = False
    physics_floor: bool = False
    floor_frames: int = 25
    representation: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ModelConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"unknown settings for {cls.__name__}: {', '.join(unknown)} (known: {', '.join(sorted(known))})"
            )
        return cls(**values)


def weighted_mse(pred: torch.Tensor, target: torch.Tensor, dim_weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean squared error over (B, T, D), each feature column scaled by ``dim_weights`` (D,).

    Columns with weight 0 (root orientation in the thesis's loss, constant columns) do not count in
    the mean, so the loss scale does not depend on how many columns are ignored.
    """
    sq = (pred - target) ** 2
    if dim_weights is None:
        return sq.mean()
    w = dim_weights.to(sq)
    return (sq * w).sum() / (w.sum() * sq.shape[0] * sq.shape[1]).clamp_min(1e-12)


def make_rnn(cell: str, input_size: int, hidden_size: int, num_layers: int, dropout: float = 0.0) -> nn.RNNBase:
    """A batch-first ``"gru"`` or ``"lstm"`` stack; dropout only between layers, so one layer gets none
    (torch warns on dropout with a single layer)."""
    try:
        rnn = {"gru": nn.GRU, "lstm": nn.LSTM}[cell.lower()]
    except KeyError:
        raise ValueError(f"rnn cell must be 'gru' or 'lstm', got {cell!r}") from None
    return rnn(input_size, hidden_size, num_layers, batch_first=True, dropout=dropout if num_layers > 1 else 0.0)


class MotionModel(nn.Module):
    """Base class: subclasses set ``config_class`` and implement ``predict_native``.

    native_frames: how many frames one call of ``predict_native`` yields (None: any number).
    trainable: False for the parameter-free baselines.
    stochastic: True for models that also draw many futures: ``sample(past, frames, k, generator)
    -> (B, k, frames, D)`` normalised (``shapecast.models.sampler``); ``forward`` is their mode.
    """

    config_class: ClassVar[type[ModelConfig]] = ModelConfig
    name: ClassVar[str] = ""
    trainable: ClassVar[bool] = True
    stochastic: ClassVar[bool] = False

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.floor: PhysicsFloor | None = None
        if config.physics_floor:
            if not config.representation:
                raise ValueError("physics_floor needs the model's representation (the trainer sets it from the store)")
            self.floor = PhysicsFloor(config.representation, config.floor_frames)
            if self.floor.layout.rep.dim != config.input_dim:
                raise ValueError(
                    f"representation {config.representation} has {self.floor.layout.rep.dim} values per frame, "
                    f"input_dim is {config.input_dim}"
                )

    @property
    def native_frames(self) -> int | None:
        return None

    def predict_native(self, past: torch.Tensor, frames: int, action: torch.Tensor | None) -> torch.Tensor:
        """past: (B, past_frames, D) -> (B, frames, D), frames <= native_frames."""
        raise NotImplementedError

    def _check_past(self, past: torch.Tensor) -> torch.Tensor:
        if past.ndim != 3 or past.shape[-1] != self.config.input_dim:
            raise ValueError(f"past must be (B, T, {self.config.input_dim}), got {tuple(past.shape)}")
        if past.shape[1] < self.config.past_frames:
            raise ValueError(f"{self.name} needs {self.config.past_frames} observed frames, got {past.shape[1]}")
        return past[:, -self.config.past_frames :]

    def action_one_hot(self, action: torch.Tensor | None, batch: int, like: torch.Tensor) -> torch.Tensor | None:
        """action: (B,) int indices (-1: no action, an all-zero row) or (B, A) one-hot -> (B, A)
        float, or None when actions are off."""
        if self.config.num_actions == 0:
            return None
        if action is None:
            raise ValueError(f"{self.name} was trained with action labels: pass action=")
        action = torch.as_tensor(action, device=like.device)
        if action.ndim == 1:
            action = action.long()
            action = nn.functional.one_hot(action.clamp_min(0), self.config.num_actions) * (action >= 0)[:, None]
        if action.shape != (batch, self.config.num_actions):
            raise ValueError(f"action must be (B,) or (B, {self.config.num_actions}), got {tuple(action.shape)}")
        return action.to(like.dtype)

    def relative(self, past: torch.Tensor) -> torch.Tensor:
        """(B, T, D) -> the frames as the network reads them: relative to the last one with
        ``relative_input``, else as they are."""
        return past - past[:, -1:] if self.config.relative_input else past

    def floor_increments(self, past: torch.Tensor, frames: int) -> torch.Tensor | None:
        """past (B, T, D) normalised observed frames -> (B, frames, D): the physics floor's change of
        each predicted frame from the last observed one (None without the floor)."""
        return None if self.floor is None else self.floor.increments(past, frames)

    @staticmethod
    def floor_chunk(increments: torch.Tensor | None, produced: int, n: int) -> torch.Tensor | float:
        """The floor's share of predicted frames produced .. produced + n - 1, a chunk predicted
        from a context that ends at frame produced - 1 (the observed frame for the first): its
        increments from that frame, which the context already holds (0 without the floor)."""
        if increments is None:
            return 0.0
        chunk = increments[:, produced : produced + n]
        return chunk - increments[:, produced - 1 : produced] if produced else chunk

    def forward(self, past: torch.Tensor, frames: int, action: torch.Tensor | None = None) -> torch.Tensor:
        """past: (B, T_in >= past_frames, D) normalised -> (B, frames, D) normalised predictions."""
        context = self._check_past(past)
        if frames < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        floor = self.floor_increments(context, frames)
        anchor = context[:, -1:] if self.config.relative_input else None
        context = self.relative(context)
        chunk = self.native_frames or frames
        outputs: list[torch.Tensor] = []
        produced = 0
        while produced < frames:
            n = min(chunk, frames - produced)
            # The network predicts on top of zero-velocity from its context; the floor's increments
            # ride on it, and the next chunk reads the sum (the motion as forecast so far).
            out = self.predict_native(context, n, action) + self.floor_chunk(floor, produced, n)
            outputs.append(out)
            produced += n
            if produced < frames:
                context = torch.cat([context, out], dim=1)[:, -self.config.past_frames :]
        pred = torch.cat(outputs, dim=1)
        return pred if anchor is None else pred + anchor

    def loss(
        self,
        past: torch.Tensor,
        future: torch.Tensor,
        action: torch.Tensor | None = None,
        dim_weights: torch.Tensor | None = None,
        future_term: FutureTerm | None = None,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """past: (B, T_in, D), future: (B, T_out, D) -> (scalar loss, {term: detached scalar} for logs)."""
        pred = self(past, future.shape[1], action)
        mse = weighted_mse(pred, future, dim_weights)
        return with_future_term(mse, {"mse": mse.detach()}, pred, future_term)


def with_future_term(
    loss: torch.Tensor, terms: dict[str, torch.Tensor], pred: torch.Tensor, future_term: FutureTerm | None
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """``loss`` plus ``future_term(pred)`` (pred: (B, T_out, D) normalised), its parts added to ``terms``."""
    if future_term is None:
        return loss, terms
    extra, extra_terms = future_term(pred)
    return loss + extra, {**terms, **extra_terms}
