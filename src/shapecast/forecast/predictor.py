"""``Predictor``: a trained (or baseline) model with its normalisation, on raw motion.

    p = Predictor.load("runs/x/best.pt")          # or Predictor.load() for the bundled dct_mlp
    forecast = p.predict(motion, frames=25)        # Motion with 25 predicted frames appended
    future = p.predict_features(past, frames=25)   # (B, T_in, D) raw features -> (B, 25, D) raw

Columns the model was trained without (``loss_dims_ignored``: root orientation in the thesis's loss,
constant columns) are not predictions of anything; they are held at their last observed value.

Robust inputs (docs/models.md): canonical SMPL poses, canonical yaw and the range check, the steps
around the network (``forecast.steps.ForecastSteps``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.data.representation import get_representation
from shapecast.data.resample import resample
from shapecast.device import select_device
from shapecast.errors import InputError
from shapecast.forecast.checkpoint import load_checkpoint
from shapecast.forecast.steps import ForecastSteps, RangeCheck
from shapecast.models import build_model, model_class
from shapecast.models.base import MotionModel

__all__ = [
    "Predictor",
    "load_predictor",
    "resolve_checkpoint",
    "baseline_predictor",
    "damped_velocity_predictor",
    "BASELINES",
    "bundled_checkpoint",
    "BUNDLED",
]
_CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
BUNDLED = {"dct_mlp": "dct_mlp_cmu_smpl.pt", "martinez": "martinez_cmu_smpl.pt", "sampler": "sampler_cmu_smpl.pt"}


def bundled_checkpoint(name: str = "dct_mlp") -> Path:
    """Path of a pretrained checkpoint shipped in the package (trained on the bundled CMU sample)."""
    if name not in BUNDLED:
        raise InputError(f"no bundled checkpoint {name!r} (bundled: {', '.join(BUNDLED)})")
    path = _CHECKPOINT_DIR / BUNDLED[name]
    if not path.is_file():
        raise InputError("bundled checkpoint missing from this install", path)
    return path


def resolve_checkpoint(path: str | Path | None) -> Path:
    """A checkpoint's path: ``path`` itself, or where no such file exists and ``path`` names a bundled
    checkpoint (dct_mlp, martinez, sampler), that one; ``None``: the bundled dct_mlp."""
    if path is None:
        return bundled_checkpoint("dct_mlp")
    if not Path(path).exists() and str(path) in BUNDLED:
        return bundled_checkpoint(str(path))
    return Path(path)


def load_predictor(path: str | Path | None = None, device: str | torch.device = "cpu") -> Predictor:
    """A trained checkpoint (a path, a bundled one's name, ``None``: the bundled dct_mlp) as a ``Predictor``."""
    path = resolve_checkpoint(path)
    if not path.exists():
        raise InputError(f"checkpoint not found (a file, or a bundled one: {', '.join(BUNDLED)})", path)
    return Predictor.load(path, device=device)


BASELINES = ("zero_velocity", "constant_velocity", "damped_velocity")
"""The parameter-free baselines every table that scores positions shows (``shapecast evaluate``, ``shapecast demo``)."""


def baseline_predictor(
    name: str, data, device: str | torch.device = "cpu", fitted_on: str | Path | None = None
) -> Predictor:
    """A parameter-free model by name, for the representation and fps of ``data`` (an ``EvalData``);
    ``damped_velocity`` with its damping fitted to the train split of the store ``fitted_on``
    (default: ``data``'s own store)."""
    try:
        if model_class(name).trainable:
            raise InputError(f"model {name!r} must be trained: give its --checkpoint")
        if name == "damped_velocity":
            return damped_velocity_predictor(
                fitted_on or data.path, representation=data.representation.name, fps=data.fps, device=device
            )
        return Predictor.from_model(
            name, representation=data.representation.name, fps=data.fps, past_frames=2, device=device
        )
    except ValueError as e:
        raise InputError(str(e)) from None


def damped_velocity_predictor(
    store_path: str | Path,
    split: str = "train",
    representation: str | None = None,
    fps: float | None = None,
    device: str | torch.device = "cpu",
) -> Predictor:
    """The damped-velocity baseline (the physics floor alone) with its damping fitted to the
    ``split`` sequences of a packed store (``shapecast.models.floor.fit_steps``); representation
    and fps, when given, must be the store's (the data it will be scored on)."""
    from shapecast.data.store import Store
    from shapecast.models.floor import fit_steps

    with Store(store_path) as store:
        if representation is not None and store.representation != representation:
            raise InputError(
                f"damped_velocity fitted on {store.representation} motion cannot forecast {representation}", store_path
            )
        if fps is not None and abs(store.fps - fps) > 1e-6:
            raise InputError(f"damped_velocity fitted at {store.fps:g} fps cannot run at {fps:g} fps", store_path)
        sequences = [torch.as_tensor(store.features(n), dtype=torch.float32) for n in store.split(split)]
        predictor = Predictor.from_model(
            "damped_velocity", representation=store.representation, fps=store.fps, device=device
        )
        try:
            steps = fit_steps(sequences, store.representation, predictor.model.config.floor_frames)
        except ValueError as e:
            raise InputError(f"damped_velocity: {e}", store_path) from None
    predictor.model.floor.set_steps(steps)
    predictor.source = f"<damped_velocity fitted on {Path(store_path).name}:{split}>"
    return predictor


class Predictor:
    """model: a MotionModel on normalised features; mean, std: (D,) the normalisation;
    representation: feature layout name; fps: frame rate the model runs at; actions: one-hot names
    (MA models); hold_dims: columns copied from the last observed frame instead of predicted;
    canonical_yaw: the model was trained on heading-canonical windows (``data.canonical_yaw``);
    canonical_smpl: it was trained on canonical SMPL poses (smpl72: inputs are canonicalised);
    range_check: score smpl72 inputs with the bundled pose prior and fall back towards the
    model's damped extrapolation (zero-velocity without the physics floor) where they are out of
    range (``last_range_check`` holds the last result); name: what reports call it, set by whoever
    scores it beside others (empty: its model's name, ``evaluation.evaluate.model_label``)."""

    def __init__(
        self,
        model: MotionModel,
        mean: torch.Tensor,
        std: torch.Tensor,
        representation: str = "smpl72",
        fps: float = 25.0,
        actions: Sequence[str] = (),
        hold_dims: Sequence[int] = (),
        device: str | torch.device = "auto",
        source: str = "",
        train_config: dict[str, Any] | None = None,
        canonical_yaw: bool = False,
        range_check: bool = True,
        canonical_smpl: bool = False,
    ):
        self.rep = get_representation(representation)
        self.device = select_device(device) if isinstance(device, str) else device
        self.model = model.to(self.device).eval()
        self.mean = torch.as_tensor(mean, dtype=torch.float32).to(self.device)
        self.std = torch.as_tensor(std, dtype=torch.float32).to(self.device)
        if self.mean.shape != (self.rep.dim,) or self.std.shape != (self.rep.dim,):
            raise InputError(f"normalisation must be ({self.rep.dim},) for {representation}", source or None)
        self.fps = float(fps)
        self.actions = list(actions)
        self.hold_dims = list(hold_dims)
        self.source = source
        self.name = ""
        self.train_config = train_config or {}
        if canonical_yaw and self.rep.name != "smpl72":
            raise InputError(f"canonical yaw is implemented for smpl72 only, not {representation}", source or None)
        self.canonical_yaw = canonical_yaw
        self.canonical_smpl = canonical_smpl and self.rep.name == "smpl72"
        self.range_check = range_check and self.rep.name == "smpl72"  # the prior is on SMPL poses
        self.last_range_check: RangeCheck | None = None
        self.steps = self.forecast_steps()

    def forecast_steps(self, range_check: bool | None = None, skeleton=None) -> ForecastSteps:
        """This predictor's ``ForecastSteps`` (range_check None: as the predictor does it)."""
        range_check = self.range_check if range_check is None else range_check
        return ForecastSteps(
            self.model,
            self.mean,
            self.std,
            self.rep,
            self.canonical_smpl,
            self.canonical_yaw,
            range_check,
            self.hold_dims,
            skeleton,
        )

    @property
    def representation(self) -> str:
        return self.rep.name

    @property
    def past_frames(self) -> int:
        return self.model.config.past_frames

    @property
    def model_name(self) -> str:
        return self.model.name

    def __repr__(self) -> str:
        return f"Predictor({self.model_name}, {self.representation}, {self.fps:g} fps, past_frames={self.past_frames})"

    @classmethod
    def load(
        cls, path: str | Path | None = None, device: str | torch.device = "auto", range_check: bool = True
    ) -> Predictor:
        """A trained checkpoint (a path, a bundled one's name, ``None``: the bundled dct_mlp)."""
        path = resolve_checkpoint(path)
        ckpt = load_checkpoint(path)
        m = ckpt["model"]
        try:
            model = build_model(m["name"], m["config"])
            model.load_state_dict(m["state"])
        except (ValueError, KeyError, RuntimeError, TypeError) as e:
            raise InputError(f"checkpoint model does not load: {str(e).splitlines()[0]}", path) from None
        data = ckpt["train_config"].get("data", {})
        return cls(
            model,
            ckpt["stats"]["mean"],
            ckpt["stats"]["std"],
            ckpt["representation"],
            ckpt["fps"],
            ckpt.get("actions", []),
            ckpt.get("loss_dims_ignored", []),
            device,
            str(path),
            ckpt["train_config"],
            bool(data.get("canonical_yaw", False)),
            range_check,  # checkpoints from before the option: False
            bool(ckpt.get("canonical_smpl", False)),
        )

    @classmethod
    def from_model(
        cls,
        name: str,
        representation: str = "smpl72",
        fps: float = 25.0,
        past_frames: int | None = None,
        mean: Any = None,
        std: Any = None,
        device: str | torch.device = "cpu",
        range_check: bool = False,
        **settings: Any,
    ) -> Predictor:
        """A model made from settings, not trained (the baselines; or any model for tests). No
        range check by default: an untrained model has no training range to leave."""
        rep = get_representation(representation)
        if past_frames is not None:
            settings["past_frames"] = past_frames
        try:
            model_class(name)
        except ValueError as e:  # a name the user typed (--model)
            raise InputError(str(e)) from None
        model = build_model(name, input_dim=rep.dim, representation=rep.name, **settings)
        mean = torch.zeros(rep.dim) if mean is None else mean
        std = torch.ones(rep.dim) if std is None else std
        return cls(model, mean, std, representation, fps, device=device, source=f"<{name}>", range_check=range_check)

    def _action_ids(self, action, batch: int) -> torch.Tensor | None:
        """(B,) indices into ``actions`` for a model trained with them, None for one without. An
        unlabelled input (action None or "") gets -1, the model's no-action input (an all-zero
        one-hot), with a warning."""
        if not self.actions:
            return None
        names = [action] * batch if action is None or isinstance(action, str) else list(action)
        unknown = sorted({a for a in names if a and a not in self.actions})
        if unknown or len(names) != batch:
            raise InputError(
                f"actions must be {batch} of: {', '.join(self.actions)} (got {unknown or len(names)})",
                self.source or None,
            )
        if not all(names):
            warnings.warn(
                f"unlabelled motion: {self.model_name} was trained with action labels ({', '.join(self.actions)}); "
                "it gets the no-action input (an all-zero one-hot)",
                stacklevel=4,
            )
        return torch.tensor([self.actions.index(a) if a else -1 for a in names], device=self.device)

    @torch.no_grad()
    def predict_features(self, past, frames: int = 25, action: str | Sequence[str] | None = None):
        """past: (B, T_in, D) or (T_in, D) raw features (numpy or torch), T_in >= past_frames ->
        (B, frames, D) / (frames, D) raw predicted features, same array type (and device) as ``past``.
        A sampler gives its deterministic forecast (its mode, ``MotionModel.stochastic``)."""
        return self._forecast(past, frames, action)

    @torch.no_grad()
    def sample_features(
        self, past, frames: int = 25, k: int = 50, seed: int = 0, action: str | Sequence[str] | None = None
    ):
        """Futures drawn by a sampler: past (B, T_in, D) or (T_in, D) raw -> (B, k, frames, D) /
        (k, frames, D) raw, the sample axis after the batch axis; the same seed draws the same
        futures (on the same device). Inputs go through what ``predict_features`` does to them,
        each sample's forecast likewise. A deterministic model has one future: InputError (the
        diversity protocol scores one as k copies of it, ``shapecast.evaluation.diversity.Copies``)."""
        if not self.model.stochastic:
            raise InputError(
                f"{self.model_name} is deterministic: it forecasts one future, it cannot draw samples "
                "(train a sampler: model.name sampler, docs/diverse.md)",
                self.source or None,
            )
        if k < 1:
            raise InputError(f"samples must be >= 1, got {k}", self.source or None)
        return self._forecast(past, frames, action, samples=(k, seed))

    def _forecast(self, past, frames: int, action, samples: tuple[int, int] | None = None):
        """``predict_features`` (samples None) or ``sample_features`` (samples (k, seed))."""
        is_numpy = not torch.is_tensor(past)
        x = torch.as_tensor(np.asarray(past)) if is_numpy else past
        single = x.ndim == 2
        x = x[None] if single else x
        if x.ndim != 3 or x.shape[-1] != self.rep.dim:
            raise InputError(
                f"past must be (B, T, {self.rep.dim}) {self.representation} features, got {tuple(np.shape(past))}",
                self.source or None,
            )
        if x.shape[1] < self.past_frames:
            raise InputError(
                f"{self.model_name} needs at least {self.past_frames} observed frames, got {x.shape[1]}",
                self.source or None,
            )
        if frames < 1:
            raise InputError(f"frames must be >= 1, got {frames}", self.source or None)
        out_device, out_dtype = x.device, x.dtype
        x = x[:, -self.past_frames :].to(self.device, torch.float32)
        if not torch.isfinite(x).all():
            raise InputError("past contains NaN or Inf", self.source or None)
        canon, norm, yaw = self.steps.observe(x)
        ids = self._action_ids(action, x.shape[0])
        batch, k = x.shape[0], 1
        if samples is None:
            pred = self.model(norm, frames, ids)
        else:
            k, seed = samples
            generator = torch.Generator(device=self.device).manual_seed(int(seed))
            # (B, k, F, D) -> (B * k, F, D): each sample is put back onto its input like a forecast.
            pred = self.model.sample(norm, frames, k, generator, ids).flatten(0, 1)
            x, canon = x.repeat_interleave(k, 0), canon.repeat_interleave(k, 0)
            yaw = None if yaw is None else yaw.repeat_interleave(k, 0)
        self.last_range_check, weight = None, None
        if self.range_check:
            nll, w = self.steps.range_weight(canon[::k])
            self.last_range_check = RangeCheck(nll.cpu().numpy(), w.cpu().numpy(), fallback=self.steps.fallback_name)
            if self.last_range_check.flagged.any():
                warnings.warn(
                    self.last_range_check.note(), stacklevel=4
                )  # past torch.no_grad and predict_features to the caller
                weight = w.repeat_interleave(k, 0)
        pred = self.steps.finish(pred, x, canon, yaw, weight)
        if samples is not None:
            pred = pred.view(batch, k, *pred.shape[1:])
        pred = pred[0] if single else pred
        dtype = out_dtype if out_dtype.is_floating_point else torch.float32
        pred = pred.to(out_device, dtype)
        return pred.numpy() if is_numpy else pred

    def predict(self, motion: Motion | SkeletonMotion, frames: int = 25, action: str | None = None):
        """The motion (resampled to the model's fps if needed) with ``frames`` predicted frames
        appended; ``predicted_from`` marks the first. Root translation of SMPL motion continues at
        the mean velocity of the last 0.2 s (the models predict rotations only). A sampler gives
        its deterministic forecast (its mode)."""
        motion = self._observed(motion, action)
        return motion.extended(self.predict_features(motion.features, frames, self._action_of(motion, action)))

    def sample(
        self, motion: Motion | SkeletonMotion, frames: int = 25, k: int = 50, seed: int = 0, action: str | None = None
    ) -> list:
        """``k`` futures of the motion drawn by a sampler (``sample_features``): a list of ``k``
        motions, each the (resampled) input with its own ``frames`` predicted frames appended, as
        ``predict`` returns one; the same seed gives the same list."""
        motion = self._observed(motion, action)
        futures = self.sample_features(motion.features, frames, k, seed, self._action_of(motion, action))
        return [motion.extended(f) for f in futures]

    def _observed(self, motion: Motion | SkeletonMotion, action: str | None) -> Motion | SkeletonMotion:
        """The motion checked against the model and resampled to its fps."""
        kind = motion.representation
        if kind is None:
            raise InputError(
                f"{type(motion).__name__} of a mocap rig, not motion a model reads "
                "(retarget it first: shapecast convert)",
                motion.source or None,
            )
        if kind != self.representation:
            raise InputError(
                f"this model predicts {self.representation} motion, the input is {kind}", motion.source or None
            )
        motion = resample(motion, self.fps)
        if motion.num_frames < self.past_frames:
            raise InputError(
                f"{self.model_name} needs at least {self.past_frames} observed frames at {self.fps:g} fps, "
                f"the motion has {motion.num_frames}",
                motion.source or None,
            )
        return motion

    def _action_of(self, motion: Motion | SkeletonMotion, action: str | None) -> str | None:
        return (motion.action or None) if self.actions and action is None else action
