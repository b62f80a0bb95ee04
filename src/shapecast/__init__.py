"""shapecast: forecast human motion with body shape."""

from shapecast._version import __version__
from shapecast.data.motion import Motion

__all__ = ["Motion", "Predictor", "Forecaster", "__version__"]


def __getattr__(name):
    # Predictor pulls in the models, Forecaster numba too; import each only when asked for.
    if name == "Predictor":
        from shapecast.forecast.predictor import Predictor

        return Predictor
    if name == "Forecaster":
        from shapecast.forecast.stream import Forecaster

        return Forecaster
    raise AttributeError(name)
