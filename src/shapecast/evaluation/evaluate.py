"""Score predictors on a packed store under a protocol: every metric, per action, per predicted frame.

The flow of one evaluation: the protocol picks test windows per action; each predictor gets the
observed frames (un-normalised features) and predicts the rest; predictions and ground truth go
through the normalise -> un-normalise round trip of the published protocol (columns constant in the
statistics set come back as their mean, exactly as Martinez et al.'s ``unNormalizeData``); then

- ``euler``: Euler error of each predicted frame, std filter over the window's predicted frames;
- ``euler_all``: the same over the whole window (observed frames count with error 0, as the
  thesis's model outputs them from the input), mean over the window up to the horizon;
- ``expmap`` / ``expmap_all``: L2 of the exp-map difference, predicted frame / whole-window mean;
- ``expmap_norm_mse``: mean squared error of normalised features over the whole window (the loss);
- ``mpjpe_mm``: mean joint error by FK with the sequence's skeleton (SMPL: its betas), root
  orientation and translation zeroed in both (as Mao et al.'s Human3.6M protocol).

Root columns (translation and orientation) never count. Results: mean over windows per action;
``average`` is the mean over actions.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from shapecast.data.representation import Representation, get_representation
from shapecast.errors import InputError
from shapecast.evaluation.metrics import euler_error, expmap_error, mpjpe_mm, normalised_mse
from shapecast.evaluation.protocols import Protocol, SequenceRef

__all__ = ["METRICS", "EvalData", "EvalResult", "load_eval_data", "evaluate_predictor", "model_label"]

METRICS = ("euler", "euler_all", "expmap", "expmap_all", "expmap_norm_mse", "mpjpe_mm")
WHOLE_WINDOW = {"euler_all", "expmap_all", "expmap_norm_mse"}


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
            seqs.append(SequenceRef(name, str(a.get("action", "")), len(x), str(a.get("subject", "")), str(a.get("subaction", ""))))
        return EvalData(
            str(path), store.rep, store.fps, store.mean, store.std, store.constant_dims, seqs, feats, betas, tuple(store.actions)
        )


@dataclass
class EvalResult:
    """One predictor under one protocol. curves: {action: {metric: (predicted_frames,)}}, where a
    per-frame metric holds the error of predicted frame k and a whole-window metric the mean over
    the window up to predicted frame k; windows: {action: count}."""

    model: str
    protocol: str
    fps: float
    curves: dict[str, dict[str, np.ndarray]]
    windows: dict[str, int]

    def average(self) -> dict[str, np.ndarray]:
        """{metric: mean over actions of the per-action curves}."""
        metrics = next(iter(self.curves.values())).keys()
        return {m: np.mean([c[m] for c in self.curves.values()], axis=0) for m in metrics}

    def value(self, action: str, metric: str, horizon_ms: float) -> float:
        curve = self.average()[metric] if action == "average" else self.curves[action][metric]
        return float(curve[round(horizon_ms * self.fps / 1000.0) - 1])


def model_label(predictor) -> str:
    """The name a predictor is reported under (a Predictor's model name unless one was set)."""
    return getattr(predictor, "name", None) or getattr(predictor, "model_name", None) or "model"


def _predict(predictor, past: torch.Tensor, frames: int, action: str, actions: tuple[str, ...]) -> torch.Tensor:
    kwargs = {}
    if "action" in inspect.signature(predictor.predict_features).parameters:
        kwargs["action"] = [action] * past.shape[0]
    with torch.no_grad():
        return predictor.predict_features(past, frames, **kwargs)


def _window_metrics(
    pred: torch.Tensor, gt: torch.Tensor, observed: int, data: EvalData, betas: torch.Tensor | None, joints
) -> dict[str, torch.Tensor]:
    """pred, gt: (B, O + P, D) round-tripped windows (pred's first O frames are gt's) ->
    {metric: (B, P)}."""
    rep = data.representation
    ignored = list(rep.translation_dims) + list(rep.root_orientation_dims)
    p = pred.shape[1] - observed
    n_frames = torch.arange(observed + 1, observed + p + 1, device=pred.device, dtype=torch.float64)

    def window_mean(per_frame: torch.Tensor) -> torch.Tensor:  # (B, O + P) -> (B, P): mean over frames < O + k
        return per_frame.double().cumsum(-1)[:, observed:] / n_frames

    mean = torch.as_tensor(data.mean, device=pred.device)
    std = torch.as_tensor(data.std, device=pred.device)
    out = {
        "euler": euler_error(pred[:, observed:], gt[:, observed:], rep.rotation_start, ignored),
        "euler_all": window_mean(euler_error(pred, gt, rep.rotation_start, ignored)),
        "expmap": expmap_error(pred[:, observed:], gt[:, observed:], ignored).double(),
        "expmap_all": window_mean(expmap_error(pred, gt, ignored)),
        "expmap_norm_mse": window_mean(normalised_mse((pred - mean) / std, (gt - mean) / std, ignored)),
    }
    fut_p = rep.zero_root(pred[:, observed:], translation=True)
    fut_g = rep.zero_root(gt[:, observed:], translation=True)
    out["mpjpe_mm"] = mpjpe_mm(rep.joints_m(fut_p, betas=betas), rep.joints_m(fut_g, betas=betas), joints).double()
    return out


def evaluate_predictor(
    predictor,
    data: EvalData,
    protocol: Protocol,
    windows: dict[str, list] | None = None,
    batch_size: int = 256,
    device: str | torch.device = "cpu",
    progress=None,
) -> EvalResult:
    """Run ``predictor`` (``predict_features(past (B, T_in, D) un-normalised, frames)``, ``past_frames``,
    ``fps``) on the protocol's windows of ``data``. ``progress``: an optional rich Progress."""
    if protocol.fps is not None and abs(data.fps - protocol.fps) > 1e-6:
        raise InputError(f"protocol {protocol.name} is defined at {protocol.fps:g} fps, the store has {data.fps:g} fps", data.path)
    pred_fps = getattr(predictor, "fps", None)
    if pred_fps is not None and abs(pred_fps - data.fps) > 1e-6:
        raise InputError(f"model {model_label(predictor)} runs at {pred_fps:g} fps, the store at {data.fps:g} fps", data.path)
    if windows is None:
        windows = protocol.windows(data.sequences)
    if not windows:
        raise InputError(f"protocol {protocol.name} found no test window", data.path)
    obs, fut = protocol.observed_frames, protocol.predicted_frames
    context = max(int(getattr(predictor, "past_frames", obs)), obs)
    device = torch.device(device)
    const = torch.as_tensor(data.constant_dims, dtype=torch.bool, device=device)
    mean = torch.as_tensor(data.mean, dtype=torch.float32, device=device)
    joints = protocol.mpjpe_joints.get(data.representation.skeleton_name)

    def roundtrip(x: torch.Tensor) -> torch.Tensor:
        return torch.where(const, mean, x)

    task = progress.add_task(f"{model_label(predictor)} {protocol.name}", total=sum(map(len, windows.values()))) if progress else None
    curves, counts = {}, {}
    for action, wins in windows.items():
        sums: dict[str, torch.Tensor] = {}
        for b0 in range(0, len(wins), batch_size):
            chunk = wins[b0 : b0 + batch_size]
            segs = []
            for w in chunk:
                first = w.start + obs - context
                if first < 0:
                    raise InputError(f"model needs {context} observed frames; window at {w.start} of {w.sequence} has {w.start + obs}", data.path)
                segs.append(data.features[w.sequence][first : w.start + obs + fut])
            seg = torch.as_tensor(np.stack(segs), device=device)
            gt = roundtrip(seg[:, context - obs :])
            future = _predict(predictor, seg[:, :context], fut, action, data.actions)
            if future.shape != (len(chunk), fut, seg.shape[-1]):
                raise InputError(f"model returned {tuple(future.shape)}, expected {(len(chunk), fut, seg.shape[-1])}")
            if not torch.isfinite(future).all():
                raise InputError(f"model {model_label(predictor)} predicted NaN or Inf for {action!r}")
            pred = torch.cat([gt[:, :obs], roundtrip(future.to(gt))], dim=1)
            betas = None
            if data.representation.skeleton_name == "smpl24":
                betas = torch.as_tensor(np.stack([data.betas.get(w.sequence, np.zeros(10, np.float32)) for w in chunk]), device=device)
            for name, value in _window_metrics(pred, gt, obs, data, betas, joints).items():
                sums[name] = sums.get(name, 0) + value.sum(0)
            if progress:
                progress.advance(task, len(chunk))
        curves[action] = {m: (sums[m] / len(wins)).cpu().numpy() for m in METRICS}
        counts[action] = len(wins)
    return EvalResult(model_label(predictor), protocol.name, data.fps, curves, counts)

