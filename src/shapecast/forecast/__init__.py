"""Forecasting with a trained (or baseline) model: ``Predictor`` on whole clips, the steps around
its network (``ForecastSteps``, ``steps.py``; their compiled twin ``steps_numba.py``), the streaming
``Forecaster`` fed frame by frame (``stream.py``), the checkpoint format it loads (``checkpoint.py``)
and the ONNX export and its runner (``export_onnx``, ``OnnxForecaster``).

    from shapecast.forecast import Predictor, Forecaster
"""

from importlib import import_module

__all__ = ["Predictor", "ForecastSteps", "RangeCheck", "load_predictor", "Forecaster", "export_onnx", "OnnxForecaster"]
# Each name is imported when first asked for: the streaming kernels load numba, the export onnx.
_MODULE = {
    "Predictor": "predictor",
    "load_predictor": "predictor",
    "ForecastSteps": "steps",
    "RangeCheck": "steps",
    "Forecaster": "stream",
    "export_onnx": "onnx_export",
    "OnnxForecaster": "onnx_export",
}


def __getattr__(name):
    if name not in _MODULE:
        raise AttributeError(name)
    return getattr(import_module(f"{__name__}.{_MODULE[name]}"), name)
