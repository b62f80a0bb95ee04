"""One evaluation run: load the store and the predictors, pick the windows once, score every model,
write the report and sample renders. What ``shapecast evaluate`` and the benchmark suite call."""

from __future__ import annotations

import platform
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import torch
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

import shapecast
from shapecast.errors import InputError
from shapecast.evaluation.evaluate import EvalData, EvalResult, evaluate_predictors, load_eval_data, model_label
from shapecast.evaluation.protocols import Protocol, get_protocol
from shapecast.evaluation.report import write_report

__all__ = ["EvaluationRun", "primary_metric", "load_predictor", "baseline_predictor", "run_evaluation", "progress_bar"]


@dataclass
class EvaluationRun:
    results: list[EvalResult]
    paths: dict[str, Path]
    protocol: str
    primary_metric: str
    horizons_ms: tuple[float, ...]


def primary_metric(protocol: Protocol) -> str:
    """The metric a protocol's published tables report: MPJPE for the 3D protocols, else Euler."""
    return "mpjpe_mm" if protocol.name.startswith(("mao256", "all")) else "euler"


def progress_bar() -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())


def load_predictor(path: str | Path, device: str = "cpu"):
    """A trained checkpoint as a Predictor (the models engineer's ``shapecast.training.Predictor``)."""
    from shapecast.training.predictor import Predictor

    path = Path(path)
    if not path.exists():
        raise InputError("checkpoint not found", path)
    return Predictor.load(path, device=device)


def baseline_predictor(name: str, data: EvalData, device: str = "cpu"):
    """A parameter-free model by name, for the store's representation and fps."""
    from shapecast.models import model_class
    from shapecast.training.predictor import Predictor

    try:
        if model_class(name).trainable:
            raise InputError(f"model {name!r} must be trained: give its --checkpoint")
        return Predictor.from_model(name, representation=data.representation.name, fps=data.fps, past_frames=2, device=device)
    except ValueError as e:
        raise InputError(str(e)) from None


def _unique_names(predictors: list, sources: list[str]) -> None:
    names = [model_label(p) for p in predictors]
    for i, (p, src) in enumerate(zip(predictors, sources)):
        if names.count(names[i]) > 1:
            p.name = f"{names[i]} ({src})"
        else:
            p.name = names[i]


def run_evaluation(
    data_path: str | Path,
    checkpoints: list[Path],
    models: list[str],
    protocol_name: str,
    out_dir: str | Path,
    stride: int | None = None,
    split: str = "test",
    horizons_ms: tuple[float, ...] | None = None,
    renders: int = 1,
    device: str = "cpu",
    batch_size: int = 256,
    predictors: list | None = None,
    title: str | None = None,
    intro: str = "",
) -> EvaluationRun:
    """Score every checkpoint, named baseline and given predictor object; write the report to ``out_dir``."""
    try:
        protocol = get_protocol(protocol_name, stride)
    except ValueError as e:
        raise InputError(str(e)) from None
    if horizons_ms is not None:
        protocol = replace(protocol, horizons_ms=tuple(horizons_ms))
    data = load_eval_data(data_path, split)
    try:
        protocol.horizon_indices(data.fps)
    except ValueError as e:
        raise InputError(str(e), data_path) from None
    preds = list(predictors or [])
    sources = [model_label(p) for p in preds]
    for c in checkpoints:
        preds.append(load_predictor(c, device))
        sources.append(Path(c).stem)
    for m in models:
        preds.append(baseline_predictor(m, data, device))
        sources.append(m)
    if not preds:
        raise InputError("nothing to evaluate: give a checkpoint or a model name")
    _unique_names(preds, sources)
    for p in preds:
        rep = getattr(p, "representation", data.representation.name)
        if rep != data.representation.name:
            raise InputError(f"model {p.name} predicts {rep} features, the store holds {data.representation.name}", data_path)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        windows = protocol.windows(data.sequences)
    notes = [str(w.message) for w in caught]
    for note in notes:
        warnings.warn(note, stacklevel=2)
    tested = {s.action for s in data.sequences}
    untested = [a for a in data.actions if a not in tested]
    if untested:
        notes.append(f"actions of the store without a sequence in split {split!r}: {', '.join(untested)}")
    if not windows:
        raise InputError(f"protocol {protocol.name} found no usable action in split {split!r}", data_path)
    started = time.perf_counter()
    with progress_bar() as progress:
        results = evaluate_predictors(preds, data, protocol, windows, batch_size=batch_size, device=device, progress=progress)
    seconds = time.perf_counter() - started

    metric = primary_metric(protocol)
    config = {
        "command": "evaluate",
        "data": str(data_path),
        "split": split,
        "representation": data.representation.name,
        "fps": data.fps,
        "protocol": {k: v for k, v in protocol.__dict__.items() if k != "description"},
        "models": [
            {"name": p.name, "source": getattr(p, "source", "") or s, "train_config": getattr(p, "train_config", None) or None} for p, s in zip(preds, sources)
        ],
        "windows_per_action": {a: len(w) for a, w in windows.items()},
        "primary_metric": metric,
        "device": device,
        "seconds": round(seconds, 2),
        "shapecast": shapecast.__version__ if hasattr(shapecast, "__version__") else "",
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
    samples: dict[str, Path] = {}
    if renders > 0:
        from shapecast.evaluation.samples import render_samples

        samples = render_samples(preds, data, protocol, windows, out_dir, per_action=renders, device=device)
    paths = write_report(
        results, out_dir, protocol.horizons_ms, metric, config, title=title or f"shapecast evaluate: {protocol.name} on {Path(data_path).name}",
        intro=intro, samples=samples, notes=notes,
    )  # fmt: skip
    paths.update(samples)
    return EvaluationRun(results, paths, protocol.name, metric, protocol.horizons_ms)
