"""Training: one trainer for every model (``train``), its config, checkpoints, and ``Predictor``."""

from shapecast.training.config import TrainConfig, load_config

__all__ = ["Predictor", "TrainConfig", "TrainResult", "load_config", "train"]


def __getattr__(name):
    # Loading a Predictor needs neither the trainer nor the other way round: import each when asked for.
    if name == "Predictor":
        from shapecast.training.predictor import Predictor

        return Predictor
    if name in ("TrainResult", "train"):
        from shapecast.training import trainer

        return getattr(trainer, name)
    raise AttributeError(name)
