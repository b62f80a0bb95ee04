"""What one training run reads from its store: the training windows, the fixed validation
windows, the normalisation and the store's metadata."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from shapecast.data.augment import Augmentation
from shapecast.data.store import Store
from shapecast.data.windows import WindowDataset, parse_subsample
from shapecast.errors import InputError
from shapecast.training.config import TrainConfig

__all__ = ["TrainData", "load_train_data", "no_validation"]


def no_validation(split: str) -> bool:
    return split.strip().lower() in ("", "none")


@dataclass
class TrainData:
    """train: the training windows; val_windows (N, T_in + F, D) / val_actions (N,): the fixed
    validation windows (normalised); the store's metadata; mean / std: the normalisation used
    (the store's statistics, std floored by ``data.std_floor``)."""

    train: WindowDataset
    val_windows: torch.Tensor
    val_actions: torch.Tensor
    rep: Any
    fps: float
    mean: torch.Tensor
    std: torch.Tensor
    constant_dims: torch.Tensor
    actions: list[str]
    canonical_smpl: bool


def load_train_data(config: TrainConfig, device: torch.device) -> TrainData:
    d = config.data
    try:
        stride = parse_subsample(d.subsample)[1]
    except ValueError as e:
        raise InputError(str(e)) from None
    try:
        augment = Augmentation(
            d.time_reversal,
            d.mirror,
            None if d.speed is None else tuple(d.speed),
            d.betas_spread,
            None if d.rates is None else tuple(d.rates),
            d.observed_noise_deg,
            d.observed_noise_share,
        )
    except ValueError as e:
        raise InputError(f"data: {e}") from None
    inputs = {"std_floor": d.std_floor, "canonical_yaw": d.canonical_yaw}
    with Store(d.store) as store:
        train = WindowDataset(
            store,
            d.train_split,
            d.past_frames,
            d.future_frames,
            subsample=d.subsample,
            weighting=d.weighting,
            augment=augment,
            seed=config.run.seed,
            device=device,
            **inputs,
        )
        if no_validation(d.val_split):
            windows, val_actions = (
                torch.zeros(0, d.past_frames + config.eval.future_frames, store.rep.dim),
                torch.zeros(0, dtype=torch.long),
            )
        else:
            # Validation windows do not depend on how training samples: every window equally likely,
            # not augmented, but normalised and canonicalised as the model's inputs are.
            val = WindowDataset(
                store, d.val_split, d.past_frames, config.eval.future_frames, subsample=d.subsample, **inputs
            )
            batch = val.draw(config.eval.windows, torch.Generator().manual_seed(config.eval.seed))
            windows, val_actions = torch.cat([batch["past"], batch["future"]], dim=1), batch["action"]
        return TrainData(
            train,
            windows,
            val_actions,
            store.rep,
            store.fps / stride,
            train.mean,
            train.std,
            torch.as_tensor(store.constant_dims),
            list(store.actions),
            store.canonical_smpl,
        )
