"""shapecast: forecast human motion with body shape."""

from shapecast._version import __version__
from shapecast.data.motion import Motion

__all__ = ["Motion", "Predictor", "__version__"]


def __getattr__(name):
    # Predictor pulls in the models and training stack; import it only when asked for.
    if name == "Predictor":
        from shapecast.training.predictor import Predictor

        return Predictor
    raise AttributeError(name)
