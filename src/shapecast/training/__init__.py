"""Training: one trainer for every model (``train``), its config, checkpoints, and ``Predictor``."""

from shapecast.training.config import TrainConfig, load_config
from shapecast.training.predictor import Predictor
from shapecast.training.trainer import TrainResult, train

__all__ = ["Predictor", "TrainConfig", "TrainResult", "load_config", "train"]
