"""Motion models behind one interface (``MotionModel``), found by name (``build_model``)."""

from shapecast.models.base import ModelConfig, MotionModel
from shapecast.models.registry import available_models, build_model, model_class, register_model

# Importing each file registers its model.
from shapecast.models import (  # noqa: E402,F401  isort: skip
    constant_velocity,
    damped_velocity,
    dct_mlp,
    erd,
    martinez,
    sampler,
    simple_residual,
    srivastava,
    zero_velocity,
)

__all__ = ["ModelConfig", "MotionModel", "available_models", "build_model", "model_class", "register_model"]
