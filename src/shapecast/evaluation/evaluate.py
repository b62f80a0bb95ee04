"""Score predictors on a packed store under a protocol: every metric, per action, per predicted frame.

The flow of one evaluation: the protocol picks test windows per action; each predictor gets the
observed frames (un-normalised features) and predicts the rest; for the angle metrics, predictions
and ground truth go through the normalise -> un-normalise round trip of the published protocol
(columns constant in the statistics set come back as their mean, exactly as Martinez et al.'s
``unNormalizeData``; MPJPE uses the values as stored, as Mao et al. read the files); then

- ``euler``: Euler error of each predicted frame, std filter over the window's predicted frames;
- ``euler_all``: the same over the whole window (observed frames count with error 0, as the
  thesis's model outputs them from the input), mean over the window up to the horizon;
- ``expmap`` / ``expmap_all``: L2 of the exp-map difference, predicted frame / whole-window mean;
- ``expmap_norm_mse``: mean squared error of normalised features over the whole window (the loss);
- ``mpjpe_mm``: mean joint error of each predicted frame by FK with the sequence's skeleton (SMPL:
  its betas), root orientation and translation zeroed in both (as Mao et al.'s Human3.6M protocol).

The Euler filter's std is the ground truth's by default, the prediction's with
``std_filter="prediction"`` (``shapecast.evaluation.metrics.STD_FILTERS``).

Joint-position stores (``h36m_joints66``, ``cmu_joints75``) have no angles: they are scored by
``mpjpe_mm`` alone (``metrics_for``), on the positions as stored, over the joints of the skeleton
they come from, filled in as the 3D protocols do (``Representation.full_joints_m``), so the same
motion scores the same on its exp-map store and its joint store.

Each metric is a ``Metric`` in a registry (``register_metric``): its tensor function of a
``Comparison``, its scope (per frame or whole window), its report title and decimals.

Root columns (translation and orientation) never count. Results: mean over windows per action;
``average`` is the mean over actions.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import torch

from shapecast.data.representation import Representation, get_representation
from shapecast.errors import InputError
from shapecast.evaluation.metrics import (
    STD_FILTERS,
    euler_features,
    expmap_error,
    kept_columns,
    masked_l2,
    mpjpe_mm,
    normalised_mse,
)
from shapecast.evaluation.protocols import Protocol, SequenceRef, horizon_frames
from shapecast.forecast.predictor import Predictor

__all__ = [
    "Metric",
    "GroundTruth",
    "Comparison",
    "register_metric",
    "get_metric",
    "metric_names",
    "metrics_for",
    "EvalData",
    "EvalResult",
    "load_eval_data",
    "evaluate_predictor",
    "evaluate_predictors",
    "model_label",
]

METRIC_SCOPES = ("frame", "window")
"""A metric's scope: ``frame``, the error of the predicted frame at each horizon; ``window``, the
mean over the whole window up to the horizon, the observed frames counting with error 0 (the
thesis's whole-window metrics: its model outputs them from the input)."""


@dataclass(frozen=True)
class Metric:
    """A metric by name. compute(comparison) -> (B, P) the error of each predicted frame of a batch
    (``Comparison``: the prediction beside its ground truth); ``scope`` (``METRIC_SCOPES``):
    ``window`` reports the mean up to each horizon instead; ``description``: the report's title of
    its table; ``decimals``: of its table cells; ``rotations``: it compares angles, which
    joint-position stores do not hold (they are scored by the others)."""

    name: str
    compute: Callable[[Comparison], torch.Tensor]
    description: str
    decimals: int = 2
    scope: str = "frame"
    rotations: bool = True


_METRICS: dict[str, Metric] = {}


def register_metric(metric: Metric) -> Metric:
    """Add ``metric`` to the registry: every evaluation scores it from then on (in order of
    registration), every report has its table."""
    if metric.name in _METRICS and _METRICS[metric.name] is not metric:
        raise ValueError(f"metric name {metric.name!r} already registered")
    if metric.scope not in METRIC_SCOPES:
        raise ValueError(f"metric {metric.name}: scope must be one of {', '.join(METRIC_SCOPES)}, got {metric.scope!r}")
    _METRICS[metric.name] = metric
    return metric


def get_metric(name: str) -> Metric:
    try:
        return _METRICS[name]
    except KeyError:
        raise ValueError(f"unknown metric {name!r}; available: {', '.join(_METRICS)}") from None


def metric_names() -> tuple[str, ...]:
    """Every registered metric, in order of registration."""
    return tuple(_METRICS)


def metrics_for(rep: Representation) -> tuple[str, ...]:
    """The metrics a store of representation ``rep`` is scored by."""
    return tuple(m.name for m in _METRICS.values() if not (rep.is_positions and m.rotations))


@dataclass
class EvalData:
    """The test side of a store as evaluation needs it.

    features: {name: (T, D) float32}; betas: {name: (10,)} for SMPL stores; mean/std: (D,) the
    store's statistics; constant_dims: (D,) bool, columns constant over the statistics set.
    """

    path: str
    representation: Representation
    fps: float
    mean: np.ndarray
    std: np.ndarray
    constant_dims: np.ndarray
    sequences: list[SequenceRef]
    features: dict[str, np.ndarray]
    betas: dict[str, np.ndarray] = field(default_factory=dict)
    actions: tuple[str, ...] = ()


def load_eval_data(path: str | Path, split: str = "test") -> EvalData:
    """Read the ``split`` sequences of a packed store (``shapecast.data.store.Store``)."""
    from shapecast.data.store import Store

    with Store(path) as store:
        seqs, feats, betas = [], {}, {}
        for name in store.split(split):
            x = store.features(name).astype(np.float32)
            if x.ndim != 2 or x.shape[1] != store.rep.dim:
                raise InputError(f"sequence {name}: features {x.shape}, expected (T, {store.rep.dim})", path)
            if not np.isfinite(x).all():
                raise InputError(f"sequence {name} has NaN or Inf features", path)
            feats[name] = x
            b = store.betas(name)
            if b is not None:
                betas[name] = np.asarray(b, np.float32)
            a = store.attrs(name)
            seqs.append(
                SequenceRef(
                    name, str(a.get("action", "")), len(x), str(a.get("subject", "")), str(a.get("subaction", ""))
                )
            )
        return EvalData(
            str(path),
            store.rep,
            store.fps,
            store.mean,
            store.std,
            store.constant_dims,
            seqs,
            feats,
            betas,
            tuple(store.actions),
        )


@dataclass
class EvalResult:
    """One predictor under one protocol. curves: {action: {metric: (predicted_frames,)}}, where a
    per-frame metric holds the error of predicted frame k and a whole-window metric the mean over
    the window up to predicted frame k; windows: {action: count}; distinct: {action: count of
    different windows} (random protocols draw with replacement)."""

    model: str
    protocol: str
    fps: float
    curves: dict[str, dict[str, np.ndarray]]
    windows: dict[str, int]
    distinct: dict[str, int] = field(default_factory=dict)
    nearest_horizons: bool = False  # any-fps protocols: a horizon reads the nearest predicted frame

    def average(self) -> dict[str, np.ndarray]:
        """{metric: mean over actions of the per-action curves}."""
        metrics = next(iter(self.curves.values())).keys()
        return {m: np.mean([c[m] for c in self.curves.values()], axis=0) for m in metrics}

    def value(self, action: str, metric: str, horizon_ms: float) -> float:
        curve = self.average()[metric] if action == "average" else self.curves[action][metric]
        return float(curve[horizon_frames(horizon_ms, self.fps, nearest=self.nearest_horizons) - 1])


def model_label(predictor: Predictor) -> str:
    """The name a predictor is reported under: its ``name`` where one was set, else its model's."""
    return predictor.name or predictor.model_name


def _predict(predictor: Predictor, past: torch.Tensor, frames: int, action: str) -> torch.Tensor:
    """past: (B, T, D) -> (B, frames, D), every window labelled ``action`` (a model trained without
    action labels ignores it)."""
    return predictor.predict_features(past, frames, action=[action] * past.shape[0])


class GroundTruth:
    """What every model's prediction of a batch of windows is compared with, computed once.

    raw, gt: (B, O + P, D) ground truth as stored and round-tripped (constant columns -> mean);
    betas: (B, 10) or None. Kept: ``future`` (B, P, D) round-tripped, ``joints_m`` (B, P, J, 3),
    ``ignored`` the root columns, ``rep``, ``mean`` / ``std`` (D,) the store's statistics, the
    Euler features and columns of the ground truth. The angle metrics use the round trip (Martinez et al.'s code); MPJPE
    uses the raw values, as Mao et al.'s protocol reads the files directly. std_filter: whose
    Euler std picks the Euler columns (``STD_FILTERS``). Joint-position stores: MPJPE only."""

    def __init__(
        self,
        raw: torch.Tensor,
        gt: torch.Tensor,
        observed: int,
        data: EvalData,
        betas: torch.Tensor | None,
        std_filter: str = "truth",
    ):
        rep = data.representation
        self.observed, self.rep, self.betas, self.std_filter = observed, rep, betas, std_filter
        self.joints_m = self.joints_of(raw[:, observed:])
        self.future = gt[:, observed:]
        if rep.is_positions:
            return
        self.ignored = list(rep.translation_dims) + list(rep.root_orientation_dims)
        euler = euler_features(gt.double(), rep.rotation_start)
        self.euler_observed, self.euler_future = euler[:, :observed], euler[:, observed:]
        self.keep_future = kept_columns(self.euler_future, self.ignored)  # the protocol: std over predicted frames
        self.keep_window = kept_columns(euler, self.ignored)  # the thesis's whole-window metric
        self.mean = torch.as_tensor(data.mean, device=gt.device)
        self.std = torch.as_tensor(data.std, device=gt.device)
        p = self.future.shape[1]
        self.window_frames = torch.arange(observed + 1, observed + p + 1, device=gt.device, dtype=torch.float64)

    def joints_of(self, raw: torch.Tensor) -> torch.Tensor:
        """(B, P, D) as stored -> (B, P, J, 3) metres, root zeroed (positions: filled in to the source skeleton)."""
        if self.rep.is_positions:
            return self.rep.full_joints_m(raw)
        return self.rep.joints_m(self.rep.zero_root(raw, translation=True), betas=self.betas)

    def window_mean(self, future_errors: torch.Tensor) -> torch.Tensor:
        """(B, P) errors of the predicted frames -> (B, P): mean over the window up to each predicted
        frame, the observed frames counting with error 0 (they are the input)."""
        return future_errors.double().cumsum(-1) / self.window_frames


class Comparison:
    """One batch of predictions beside its ground truth: what a ``Metric`` computes from.

    truth: the batch's ``GroundTruth``; raw_future, future: (B, P, D) the prediction as returned
    and round-tripped; mpjpe_joints: the joints MPJPE averages over (None: all). What several
    metrics read (the Euler features, the exp-map error) is computed once, when first asked."""

    def __init__(self, truth: GroundTruth, raw_future: torch.Tensor, future: torch.Tensor, mpjpe_joints):
        self.truth, self.raw_future, self.future, self.mpjpe_joints = truth, raw_future, future, mpjpe_joints

    @cached_property
    def euler_squared(self) -> torch.Tensor:
        """(B, P, D) float64: squared difference of the Euler features."""
        return (self.pred_euler - self.truth.euler_future) ** 2

    @cached_property
    def pred_euler(self) -> torch.Tensor:
        return euler_features(self.future.double(), self.truth.rep.rotation_start)

    @cached_property
    def kept(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, D) bool twice: the Euler columns of the predicted frames and of the whole window."""
        t = self.truth
        if t.std_filter == "prediction":  # the std of what the model predicted (Martinez et al.'s translate.py)
            return kept_columns(self.pred_euler, t.ignored), kept_columns(
                torch.cat([t.euler_observed, self.pred_euler], dim=1), t.ignored
            )
        return t.keep_future, t.keep_window

    @cached_property
    def expmap(self) -> torch.Tensor:
        """(B, P): the exp-map error of each predicted frame."""
        return expmap_error(self.future, self.truth.future, self.truth.ignored)

    @cached_property
    def joints_m(self) -> torch.Tensor:
        """(B, P, J, 3) metres: the predicted joints, root zeroed (``GroundTruth.joints_of``)."""
        return self.truth.joints_of(self.raw_future)


def _normalised_mse(c: Comparison) -> torch.Tensor:
    t = c.truth
    return normalised_mse((c.future - t.mean) / t.std, (t.future - t.mean) / t.std, t.ignored)


for _metric in (
    Metric("euler", lambda c: masked_l2(c.euler_squared, c.kept[0]), "Euler-angle error of the predicted frame (rad)"),
    Metric(
        "euler_all",
        lambda c: masked_l2(c.euler_squared, c.kept[1]),
        "Euler-angle error, mean over the whole window up to the horizon (rad)",
        scope="window",
    ),
    Metric("expmap", lambda c: c.expmap, "exp-map error of the predicted frame"),
    Metric(
        "expmap_all", lambda c: c.expmap, "exp-map error, mean over the whole window up to the horizon", scope="window"
    ),
    Metric(
        "expmap_norm_mse",
        _normalised_mse,
        "normalised exp-map MSE, mean over the whole window up to the horizon",
        scope="window",
    ),
    Metric(
        "mpjpe_mm",
        lambda c: mpjpe_mm(c.joints_m, c.truth.joints_m, c.mpjpe_joints),
        "MPJPE of the predicted frame (mm)",
        decimals=1,
        rotations=False,
    ),
):
    register_metric(_metric)


def _scores(
    truth: GroundTruth, raw_future: torch.Tensor, future: torch.Tensor, mpjpe_joints, metrics: tuple[str, ...]
) -> dict[str, torch.Tensor]:
    """raw_future, future: (B, P, D) prediction as returned and round-tripped -> {metric: (B, P) float64}."""
    c = Comparison(truth, raw_future, future, mpjpe_joints)
    out = {}
    for name in metrics:
        metric = _METRICS[name]
        value = metric.compute(c).double()
        out[name] = truth.window_mean(value) if metric.scope == "window" else value
    return out


def _check_predictor(predictor: Predictor, data: EvalData) -> None:
    if abs(predictor.fps - data.fps) > 1e-6:
        raise fps_mismatch(model_label(predictor), predictor.fps, data)


def fps_mismatch(label: str, fps: float, data: EvalData) -> InputError:
    """The error of a model run at another rate than the store's, with the way out."""
    return InputError(
        f"model {label} runs at {fps:g} fps, the store at {data.fps:g} fps (pack the source at the model's rate: "
        f"shapecast pack ... --fps {fps:g})",
        data.path,
    )


def evaluate_predictors(
    predictors: list[Predictor],
    data: EvalData,
    protocol: Protocol,
    windows: dict[str, list] | None = None,
    batch_size: int = 256,
    device: str | torch.device = "cpu",
    progress=None,
    std_filter: str = "truth",
) -> list[EvalResult]:
    """Run every ``Predictor`` (a checkpoint or a baseline: ``predict_features`` on un-normalised
    features, from its ``past_frames``, at its ``fps``) on the protocol's windows of ``data``; the
    ground truth side of every metric is computed once per batch of windows. ``progress``: an
    optional rich Progress. An any-fps protocol runs at the store's rate (``Protocol.at_fps``);
    ``windows``, if given, must be of that protocol. std_filter: ``truth`` | ``prediction``, see
    ``STD_FILTERS``."""
    if protocol.fps is not None and abs(data.fps - protocol.fps) > 1e-6:
        raise InputError(
            f"protocol {protocol.name} is defined at {protocol.fps:g} fps, the store has {data.fps:g} fps", data.path
        )
    if std_filter not in STD_FILTERS:
        raise InputError(f"--std-filter must be one of {', '.join(STD_FILTERS)}, got {std_filter!r}")
    protocol = protocol.at_fps(data.fps)
    for p in predictors:
        _check_predictor(p, data)
    if windows is None:
        windows = protocol.windows(data.sequences)
    if not windows:
        raise InputError(f"protocol {protocol.name} found no test window", data.path)
    obs, fut = protocol.observed_frames, protocol.predicted_frames
    contexts = [max(p.past_frames, obs) for p in predictors]
    context = max(contexts)
    device = torch.device(device)
    const = torch.as_tensor(data.constant_dims, dtype=torch.bool, device=device)
    mean = torch.as_tensor(data.mean, dtype=torch.float32, device=device)
    rep = data.representation
    # Joint stores are scored on their source skeleton (full_joints_m): its joint choice applies.
    scored_skeleton = get_representation(rep.source).skeleton_name if rep.is_positions else rep.skeleton_name
    mpjpe_joints = protocol.mpjpe_joints.get(scored_skeleton)
    metrics = metrics_for(rep)

    def roundtrip(x: torch.Tensor) -> torch.Tensor:
        return torch.where(const, mean, x)

    # Random protocols draw with replacement: score each distinct window once, weighted by its draws.
    distinct = {a: Counter(w) for a, w in windows.items()}
    total = sum(map(len, distinct.values())) * len(predictors)
    task = progress.add_task(f"{protocol.name}: {len(predictors)} model(s)", total=total) if progress else None
    sums: list[dict[str, dict[str, torch.Tensor]]] = [{} for _ in predictors]
    for action, draws in distinct.items():
        wins = list(draws)
        for b0 in range(0, len(wins), batch_size):
            chunk = wins[b0 : b0 + batch_size]
            weight = torch.tensor([draws[w] for w in chunk], dtype=torch.float64, device=device)[:, None]
            segs = []
            for w in chunk:
                if w.start + obs - context < 0:
                    raise InputError(
                        f"a model needs {context} observed frames; "
                        f"window at {w.start} of {w.sequence} has {w.start + obs}",
                        data.path,
                    )
                segs.append(data.features[w.sequence][w.start + obs - context : w.start + obs + fut])
            seg = torch.as_tensor(np.stack(segs), device=device)
            betas = None
            if data.representation.skeleton_name == "smpl24":
                betas = torch.as_tensor(
                    np.stack([data.betas.get(w.sequence, np.zeros(10, np.float32)) for w in chunk]), device=device
                )
            raw = seg[:, context - obs :]
            truth = GroundTruth(raw, roundtrip(raw), obs, data, betas, std_filter)
            for k, (p, ctx) in enumerate(zip(predictors, contexts)):
                future = _predict(p, seg[:, context - ctx : context], fut, action)
                if tuple(future.shape) != (len(chunk), fut, seg.shape[-1]):
                    raise InputError(
                        f"model {model_label(p)} returned {tuple(future.shape)}, "
                        f"expected {(len(chunk), fut, seg.shape[-1])}"
                    )
                if not torch.isfinite(future).all():
                    raise InputError(f"model {model_label(p)} predicted NaN or Inf for {action!r}")
                acc = sums[k].setdefault(action, {})
                future = future.to(seg)
                for name, value in _scores(truth, future, roundtrip(future), mpjpe_joints, metrics).items():
                    acc[name] = acc.get(name, 0) + (value * weight).sum(0)
                if progress:
                    progress.advance(task, len(chunk))
    counts = {a: len(w) for a, w in windows.items()}
    return [
        EvalResult(
            model_label(p),
            protocol.name,
            data.fps,
            {a: {m: (s[a][m] / counts[a]).cpu().numpy() for m in metrics} for a in windows},
            counts,
            {a: len(d) for a, d in distinct.items()},
            nearest_horizons=protocol.fps is None,
        )
        for p, s in zip(predictors, sums)
    ]


def evaluate_predictor(predictor: Predictor, data: EvalData, protocol: Protocol, **kwargs) -> EvalResult:
    """One predictor; see ``evaluate_predictors``."""
    return evaluate_predictors([predictor], data, protocol, **kwargs)[0]
