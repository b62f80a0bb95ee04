"""Training: one trainer for every model (``train``), its config, objective, data and validation."""

from shapecast.training.config import TrainConfig, load_config

__all__ = ["TrainConfig", "TrainResult", "load_config", "train"]


def __getattr__(name):
    # The trainer is imported when asked for: a config is read without it.
    if name in ("TrainResult", "train"):
        from shapecast.training import trainer

        return getattr(trainer, name)
    raise AttributeError(name)
