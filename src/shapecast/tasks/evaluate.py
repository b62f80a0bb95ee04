"""One evaluation run: load the store and the predictors, pick the windows once, score every model,
write the report and sample renders. What ``shapecast evaluate`` and the benchmark suite call."""

from __future__ import annotations

import math
import platform
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from shapecast._version import __version__
from shapecast.data.representation import Representation
from shapecast.errors import InputError
from shapecast.evaluation.evaluate import (
    EvalData,
    EvalResult,
    evaluate_predictors,
    load_eval_data,
    metrics_for,
    model_label,
)
from shapecast.evaluation.metrics import STD_FILTERS
from shapecast.evaluation.protocols import Protocol, get_protocol, horizon_frames
from shapecast.evaluation.report import write_report
from shapecast.forecast.predictor import BASELINES, baseline_predictor, load_predictor
from shapecast.progress import progress_bar
from shapecast.tasks.samples import render_samples

__all__ = ["EvaluationRun", "primary_metric", "run_evaluation"]


@dataclass
class EvaluationRun:
    results: list[EvalResult]
    paths: dict[str, Path]
    protocol: str
    primary_metric: str
    horizons_ms: tuple[float, ...]


def primary_metric(protocol: Protocol, representation: Representation | None = None) -> str:
    """The metric a protocol's published tables report: MPJPE for the 3D protocols (and for any
    protocol on joint positions, which have no angles), else Euler."""
    if representation is not None and representation.is_positions:
        return "mpjpe_mm"
    return "mpjpe_mm" if protocol.name.startswith(("mao256", "cmu256", "all")) else "euler"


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
    std_filter: str = "truth",
    html: bool = False,
    baselines: bool = False,
    fit_data: str | Path | None = None,
) -> EvaluationRun:
    """Score every checkpoint, named baseline and given predictor object; write the report to ``out_dir``.
    std_filter: whose std picks the Euler columns, ``truth`` (default) or ``prediction``. html: also
    write the sample renders' windows as one 3D page, ``samples/samples.html`` (needs ``renders``).
    baselines: where the protocol's table is MPJPE (``primary_metric``), add every baseline of
    ``BASELINES`` not named in ``models``: zero-velocity, constant velocity and the damped
    extrapolation, fitted on the train split of ``fit_data`` (default: ``data_path``; one without a
    train split leaves it out, with a note)."""
    try:
        protocol = get_protocol(protocol_name, stride, stochastic=False)
    except ValueError as e:
        raise InputError(str(e)) from None
    if std_filter not in STD_FILTERS:
        raise InputError(f"--std-filter must be one of {', '.join(STD_FILTERS)}, got {std_filter!r}")
    if html and renders < 1:
        raise InputError("--html shows the sample renders in 3D: give --renders 1 or more")
    data = load_eval_data(data_path, split)
    protocol = _on_store(protocol if horizons_ms is None else replace(protocol, horizons_ms=tuple(horizons_ms)), data)
    metric = primary_metric(protocol, data.representation)
    notes: list[str] = []
    preds, sources = _predictors(
        predictors, checkpoints, models, baselines and metric == "mpjpe_mm", data, device, fit_data, notes
    )
    windows = _windows(protocol, data, split, notes)
    notes += _scoring_notes(protocol, data, std_filter)
    started = time.perf_counter()
    results = _score(preds, data, protocol, windows, batch_size, device, std_filter, notes)
    config = _run_config(
        data_path,
        split,
        data,
        protocol,
        preds,
        sources,
        fit_data,
        windows,
        metric,
        std_filter,
        device,
        time.perf_counter() - started,
    )
    samples: dict[str, Path] = {}
    if renders > 0:
        samples = render_samples(preds, data, protocol, windows, out_dir, per_action=renders, device=device, html=html)
    page = samples.pop("html", None)
    if page is not None:
        notes.append(
            f"the sample windows in 3D: {Path(page).relative_to(Path(out_dir)).as_posix()} "
            "(opens in a browser, no server)"
        )
    paths = write_report(
        results,
        out_dir,
        protocol.horizons_ms,
        metric,
        config,
        title=title or f"shapecast evaluate: {protocol.name} on {Path(data_path).name}",
        metrics=metrics_for(data.representation),
        intro=intro,
        samples=samples,
        notes=notes,
    )
    paths.update(samples)
    if page is not None:
        paths["html"] = page
    return EvaluationRun(results, paths, protocol.name, metric, protocol.horizons_ms)


def _on_store(protocol: Protocol, data: EvalData) -> Protocol:
    """``protocol`` as it runs on the store's rate; a protocol the store cannot run is refused."""
    if protocol.fps is not None and abs(data.fps - protocol.fps) > 1e-6:
        raise InputError(
            f"protocol {protocol.name} is defined at {protocol.fps:g} fps, the store has {data.fps:g} fps", data.path
        )
    protocol = protocol.at_fps(data.fps)
    try:
        protocol.horizon_indices(data.fps)
    except ValueError as e:
        raise InputError(str(e), data.path) from None
    return protocol


def _predictors(
    predictors: list | None,
    checkpoints: list[Path],
    models: list[str],
    baselines: bool,
    data: EvalData,
    device: str,
    fit_data: str | Path | None,
    notes: list[str],
) -> tuple[list, list[str]]:
    """The given predictors, then the checkpoints', the named baselines and (``baselines``) every
    other baseline the data can fit (one it cannot: a note), named apart -> (predictors, sources)."""
    preds = list(predictors or [])
    sources = [model_label(p) for p in preds]
    for c in checkpoints:
        preds.append(load_predictor(c, device))
        sources.append(Path(c).stem)
    for m in models:
        preds.append(baseline_predictor(m, data, device, fit_data))
        sources.append(m)
    for m in [b for b in BASELINES if b not in models] if baselines else []:
        try:
            preds.append(baseline_predictor(m, data, device, fit_data))
            sources.append(m)
        except InputError as e:  # a baseline the data cannot fit is left out, not the whole evaluation
            notes.append(f"{m} left out: {e} (fit it on another store's train split: --fit-data)")
    if not preds:
        raise InputError("nothing to evaluate: give a checkpoint or a model name")
    _unique_names(preds, sources)
    for p in preds:
        if p.representation != data.representation.name:
            raise InputError(
                f"model {p.name} predicts {p.representation} features, the store holds {data.representation.name}",
                data.path,
            )
    return preds, sources


def _windows(protocol: Protocol, data: EvalData, split: str, notes: list[str]) -> dict[str, list]:
    """The protocol's windows of ``data``, picked once for every model; what the protocol skipped
    joins ``notes``, and every note so far is warned."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        windows = protocol.windows(data.sequences)
    notes += [str(w.message) for w in caught]
    for note in notes:
        warnings.warn(note, stacklevel=3)
    tested = {s.action for s in data.sequences}
    untested = [a for a in data.actions if a not in tested]
    if untested:
        notes.append(f"actions of the store without a sequence in split {split!r}: {', '.join(untested)}")
    if not windows:
        raise InputError(f"protocol {protocol.name} found no usable action in split {split!r}", data.path)
    return windows


def _scoring_notes(protocol: Protocol, data: EvalData, std_filter: str) -> list[str]:
    """The report's notes on how this store is scored: metrics left out, the Euler filter, horizons
    between frames."""
    notes = []
    if data.representation.is_positions:
        notes.append(
            f"the store holds joint positions ({data.representation.name}): "
            "the Euler and exp-map metrics do not apply; "
            "MPJPE is over the source skeleton's joints, filled in as the 3D protocols do"
        )
    elif std_filter != "truth":
        notes.append(
            "Euler columns are kept by the std of the prediction (--std-filter prediction), not of the ground truth"
        )
    if protocol.fps is None:
        nearest = {h: horizon_frames(h, data.fps, nearest=True) for h in protocol.horizons_ms}
        between = [
            f"{h:g} ms -> frame {n} ({n * 1000 / data.fps:.1f} ms)"
            for h, n in nearest.items()
            if not math.isclose(n, h * data.fps / 1000)
        ]
        if between:
            notes.append(
                f"at {data.fps:g} fps these horizons fall between frames, each is read at the nearest predicted frame: "
                f"{', '.join(between)}"
            )
    return notes


def _score(
    preds: list,
    data: EvalData,
    protocol: Protocol,
    windows: dict,
    batch_size: int,
    device: str,
    std_filter: str,
    notes: list[str],
) -> list[EvalResult]:
    """Every model on the windows, under one progress bar; what the models warned (each once, however
    many batches raised it) is warned again and joins ``notes``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with progress_bar() as progress:
            results = evaluate_predictors(
                preds,
                data,
                protocol,
                windows,
                batch_size=batch_size,
                device=device,
                progress=progress,
                std_filter=std_filter,
            )
    for note in dict.fromkeys(str(w.message) for w in caught):
        warnings.warn(note, stacklevel=3)
        notes.append(note)
    return results


def _run_config(
    data_path,
    split: str,
    data: EvalData,
    protocol: Protocol,
    preds: list,
    sources: list[str],
    fit_data,
    windows: dict,
    metric: str,
    std_filter: str,
    device: str,
    seconds: float,
) -> dict:
    """config.json of a run: what it scored, how, in how many seconds, with which versions."""
    return {
        "command": "evaluate",
        "data": str(data_path),
        "split": split,
        "representation": data.representation.name,
        "fps": data.fps,
        "protocol": {k: v for k, v in protocol.__dict__.items() if k != "description"},
        "models": [
            {
                "name": p.name,
                "source": p.source or s,
                "train_config": p.train_config or None,
            }
            for p, s in zip(preds, sources)
        ],
        "baselines_fitted_on": str(fit_data or data_path),
        "windows_per_action": {a: len(w) for a, w in windows.items()},
        "primary_metric": metric,
        "metrics": list(metrics_for(data.representation)),
        "std_filter": std_filter,
        "device": device,
        "seconds": round(seconds, 2),
        "shapecast": __version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
