"""Evaluation: the field's metrics and protocols, per action x horizon reports, the benchmark suite.

    from shapecast.evaluation import euler_error, mpjpe_mm, PROTOCOLS, evaluate_predictors, load_eval_data

An evaluation run with its report and renders (``shapecast evaluate``) and the benchmark suite
(``shapecast benchmark``) are tasks: ``shapecast.tasks.evaluate``, ``shapecast.tasks.benchmark``.
``validation_scores`` is the trainer's validation score.
"""

from shapecast.evaluation.evaluate import (
    EvalData,
    EvalResult,
    Metric,
    evaluate_predictor,
    evaluate_predictors,
    get_metric,
    load_eval_data,
    metric_names,
    register_metric,
)
from shapecast.evaluation.metrics import euler_error, euler_features, expmap_error, mpjpe_mm, normalised_mse
from shapecast.evaluation.protocols import PROTOCOLS, Protocol, SequenceRef, Window, get_protocol

__all__ = [
    "PROTOCOLS",
    "EvalData",
    "EvalResult",
    "Metric",
    "Protocol",
    "SequenceRef",
    "Window",
    "euler_error",
    "euler_features",
    "evaluate_predictor",
    "evaluate_predictors",
    "expmap_error",
    "get_metric",
    "get_protocol",
    "load_eval_data",
    "metric_names",
    "mpjpe_mm",
    "normalised_mse",
    "register_metric",
]
