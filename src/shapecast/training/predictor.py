"""``Predictor``: a trained (or baseline) model with its normalisation, on raw motion.

    p = Predictor.load("runs/x/best.pt")          # or Predictor.load() for the bundled dct_mlp
    forecast = p.predict(motion, frames=25)        # Motion with 25 predicted frames appended
    future = p.predict_features(past, frames=25)   # (B, T_in, D) raw features -> (B, 25, D) raw

Columns the model was trained without (``loss_dims_ignored``: root orientation in the thesis's loss,
constant columns) are not predictions of anything; they are held at their last observed value.

Robust inputs (docs/models.md): a model trained on canonical SMPL poses (retargeted mocap, the
bundled sample) sees every input brought to that form first (``canonical_smpl_poses``: an AMASS
or video fit's own bone twists and spine split become the retargeter's), and its forecast is put
back onto the input's own form: each joint keeps the offset it had from canonical at the last
observed frame, so the forecast starts exactly where the input ends. A model trained with ``data.canonical_yaw`` sees each input turned
about the vertical so that its last observed frame faces heading 0, and its forecast is turned
back. The range check (smpl72, ``range_check=True``) scores the observed poses with the bundled
pose prior and blends the forecast, where they are out of the range of real poses, towards the
model's physics floor (its damped-velocity extrapolation; zero-velocity for a model without the
floor) (``RangeCheck``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import nn

from shapecast.body.pose_prior import PosePrior
from shapecast.body.smpl import SMPL_PARENTS
from shapecast.data.augment import canonical_yaw, rotate_yaw
from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.data.representation import get_representation
from shapecast.data.resample import resample
from shapecast.errors import InputError
from shapecast.geometry.rotations import quat_conjugate, quat_product, quat_to_rotvec, rotmat_to_quat, rotvec_slerp, rotvec_to_quat, rotvec_to_rotmat
from shapecast.models import build_model, model_class
from shapecast.models.base import MotionModel
from shapecast.retarget.core import canonical_smpl_poses, locals_to_globals
from shapecast.training.checkpoint import load_checkpoint
from shapecast.training.device import select_device

__all__ = ["Predictor", "ForecastSteps", "RangeCheck", "load_predictor", "baseline_predictor", "damped_velocity_predictor", "BASELINES", "bundled_checkpoint", "BUNDLED", "RANGE_NLL_THRESHOLD", "RANGE_NLL_RAMP"]
_CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
BUNDLED = {"dct_mlp": "dct_mlp_cmu_smpl.pt", "martinez": "martinez_cmu_smpl.pt", "sampler": "sampler_cmu_smpl.pt"}


# The out-of-range check: an input is flagged where the median per-frame nll (nats) of its observed
# poses under the bundled pose prior exceeds RANGE_NLL_THRESHOLD. Calibration: the 99.9th
# percentile of the per-frame nll of the prior's own training poses (the bundled store's train
# split), measured by
#   .venv/bin/python -c "import numpy as np, torch; from shapecast.body.pose_prior import PosePrior;
#   from shapecast.data.store import Store; s = Store('src/shapecast/sample_data/cmu_smpl.h5');
#   x = torch.as_tensor(np.concatenate([s.features(n) for n in s.split('train')])).reshape(-1, 24, 3);
#   print(PosePrior.load().nll(x).quantile(0.999))"
# is -10.2 on the first sample store (11214 train frames) with its prior and -1.7 on the rebuilt
# store (18110 frames) with the prior refitted to it: a margin of 10-20 nats (chi-square of 63 dof:
# 20-40 = 1.8-3.6 sd) above it. Medians over windows of 50 frames, first / rebuilt store: train
# <= -14.5 / -10.7, test <= 8.0 / -5.1, test motion with joints 1-21 shuffled >= 40.7 / 27.6;
# 10 separates both. The forecast is blended towards the fallback (the model's damped extrapolation,
# zero-velocity without the physics floor) with weight clamp((median - threshold) / RANGE_NLL_RAMP,
# 0, 1): continuous at the threshold, all fallback 30 nats above it. Re-measure when the bundled
# prior is refitted.
RANGE_NLL_THRESHOLD = 10.0
RANGE_NLL_RAMP = 30.0


@dataclass(frozen=True)
class RangeCheck:
    """The range check of one ``predict_features`` call: median_nll (B,) nats of each input's
    observed poses, weight (B,) of the fallback in the forecast (0: the model's forecast as is);
    fallback: what it is blended towards, the model's damped extrapolation (a model with the
    physics floor) or zero-velocity."""

    median_nll: np.ndarray
    weight: np.ndarray
    threshold: float = RANGE_NLL_THRESHOLD
    fallback: str = "zero-velocity"

    @property
    def flagged(self) -> np.ndarray:
        return self.median_nll > self.threshold

    def note(self) -> str:
        """One line for the user ("" if no input is out of range)."""
        n = int(self.flagged.sum())
        if not n:
            return ""
        return (f"{n} of {len(self.weight)} input(s) outside the pose prior's range (median nll {float(self.median_nll.max()):.1f} > "
                f"{self.threshold:.1f} nats): forecast blended towards {self.fallback}, weight up to {float(self.weight.max()):.2f}")


@lru_cache(maxsize=4)
def _bundled_prior_nll(device: torch.device) -> Callable[[torch.Tensor], torch.Tensor]:
    return PosePrior.load().nll_function(device)


def _onto_input_form(pred: torch.Tensor, canon_last: torch.Tensor, input_last: torch.Tensor) -> torch.Tensor:
    """A forecast in canonical form (B, F, 72) -> the input's form: each joint's global rotation G_j
    times the constant offset O_j = G_canonical^T G_input of the last observed frame (B, 72 each).
    Its local rotation is then O_parent^T L_j O_j (the root's L_0 O_0): no FK of the forecast's
    frames; composed as quaternions, as matrices back to rotvecs (a branch per rotation) cost
    more than the rest together (50 futures of 50 frames: 61 -> 22 ms on one core)."""
    glob = lambda f: locals_to_globals(rotvec_to_rotmat(f.reshape(*f.shape[:-1], 24, 3)), SMPL_PARENTS)
    offset = rotmat_to_quat(glob(canon_last).transpose(-1, -2) @ glob(input_last))[:, None]  # (B, 1, 24, 4)
    local = quat_product(rotvec_to_quat(pred.reshape(*pred.shape[:-1], 24, 3)), offset)  # (B, F, 24, 4)
    parents = quat_conjugate(offset[:, :, list(SMPL_PARENTS[1:])])
    local = torch.cat([local[:, :, :1], quat_product(parents, local[:, :, 1:])], dim=2)
    return quat_to_rotvec(local).reshape(pred.shape).to(pred.dtype)


class ForecastSteps(nn.Module):
    """The steps of a forecast around the network, the one place they are written: ``Predictor``
    runs them and ``tasks.onnx_export`` exports ``forward`` as its graph.

    ``observe``: past (B, T, D) raw float32 -> (canon, normalised, yaw): canonical SMPL poses
    (canonical_smpl), turned to heading 0 at the last frame (canonical_yaw; yaw (B,), else None),
    normalised. The network runs on ``normalised``. ``range_weight``: the range check of canon.
    ``finish``: the network's output (B, F, D) normalised -> raw: denormalised, yaw turned back,
    blended by ``weight`` (B,) (None: not blended) towards the fallback (``fallback``: the model's
    damped extrapolation of canon, or zero-velocity), put back onto the input's own form, held
    columns copied from the last observed frame. ``skeleton``: SMPL's, made beforehand for tracing
    (None: ``canonical_smpl_poses`` makes it per call)."""

    def __init__(self, model: MotionModel, mean: torch.Tensor, std: torch.Tensor, rep, canonical_smpl: bool = False,
                 canonical_yaw: bool = False, range_check: bool = False, hold_dims: Sequence[int] = (), skeleton=None):  # fmt: skip
        super().__init__()
        self.model = model  # a submodule: its weights become an exported graph's initialisers
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.rep = rep
        self.canonical_smpl, self.canonical_yaw, self.range_check = canonical_smpl, canonical_yaw, range_check
        self.hold_dims = list(hold_dims)
        self.skeleton = skeleton

    def observe(self, past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        canon = canonical_smpl_poses(past.reshape(*past.shape[:2], 24, 3), skeleton=self.skeleton).reshape(past.shape) if self.canonical_smpl else past
        seen, yaw = canonical_yaw(canon, self.rep) if self.canonical_yaw else (canon, None)
        return canon, (seen - self.mean) / self.std, yaw

    def range_weight(self, canon: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """canon (B, T, 72) -> median nll (B,) nats of its frames under the bundled pose prior, and the
        fallback's weight (B,) (``RANGE_NLL_THRESHOLD``, ``RANGE_NLL_RAMP``)."""
        frame_nll = _bundled_prior_nll(canon.device)(canon.reshape(*canon.shape[:2], 24, 3))  # (B, T)
        # torch's median (the lower middle value) by a sort: ONNX has no median operator.
        nll = frame_nll.sort(dim=1).values[:, (frame_nll.shape[1] - 1) // 2]
        return nll, ((nll - RANGE_NLL_THRESHOLD) / RANGE_NLL_RAMP).clamp(0.0, 1.0)

    def finish(self, pred: torch.Tensor, past: torch.Tensor, canon: torch.Tensor, yaw: torch.Tensor | None, weight: torch.Tensor | None) -> torch.Tensor:
        pred = pred * self.std + self.mean
        if yaw is not None:
            pred = rotate_yaw(pred, yaw, self.rep)
        if weight is not None:
            pred = self._towards(pred, self.fallback(canon, pred.shape[1]), weight)
        if self.canonical_smpl:
            pred = _onto_input_form(pred, canon[:, -1], past[:, -1])
        if self.hold_dims:
            pred[..., self.hold_dims] = past[:, -1:, self.hold_dims]
        return pred

    def fallback(self, canon: torch.Tensor, frames: int) -> torch.Tensor:
        """canon (B, T, D) raw observed frames -> (B, frames, D) raw: the model's damped extrapolation
        of them (its physics floor; the yaw canonicalisation commutes with it), else zero-velocity."""
        if self.model.floor is None:
            return canon[:, -1:].expand(-1, frames, -1)
        return self.model.floor.extrapolate(canon, frames)

    @property
    def fallback_name(self) -> str:
        return "zero-velocity" if self.model.floor is None else "the damped extrapolation"

    def _towards(self, pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """pred, target (B, F, 72), weight (B,) -> per joint and frame slerp(pred, target, weight)
        (smpl72: every column is a rotation)."""
        j = self.rep.num_joints
        a = self.rep.features_to_rotvecs(pred)
        b = self.rep.features_to_rotvecs(target)
        w = weight[:, None, None].expand(a.shape[:-1]).to(a.dtype)
        blended = torch.where((w > 0)[..., None], rotvec_slerp(a, b, w), a)  # weight 0 keeps the model's numbers exactly
        return blended.reshape(*pred.shape[:-1], 3 * j)

    def forward(self, past: torch.Tensor, frames: int, action: torch.Tensor | None = None):
        """past (B, past_frames, D) raw float32, action (B, A) one-hot / (B,) ids or None -> forecast
        (B, frames, D) raw, and with ``range_check`` (median_nll (B,), fallback_weight (B,)) after
        it; the blend always applied (weight 0 changes nothing)."""
        canon, norm, yaw = self.observe(past)
        pred = self.model(norm, frames, action)
        if not self.range_check:
            return self.finish(pred, past, canon, yaw, None)
        nll, weight = self.range_weight(canon)
        return self.finish(pred, past, canon, yaw, weight), nll, weight


def bundled_checkpoint(name: str = "dct_mlp") -> Path:
    """Path of a pretrained checkpoint shipped in the package (trained on the bundled CMU sample)."""
    if name not in BUNDLED:
        raise InputError(f"no bundled checkpoint {name!r} (bundled: {', '.join(BUNDLED)})")
    path = _CHECKPOINT_DIR / BUNDLED[name]
    if not path.is_file():
        raise InputError("bundled checkpoint missing from this install", path)
    return path


def load_predictor(path: str | Path | None = None, device: str | torch.device = "cpu") -> "Predictor":
    """A trained checkpoint (``None``: the bundled dct_mlp) as a ``Predictor``."""
    if path is not None and not Path(path).exists():
        raise InputError("checkpoint not found", path)
    return Predictor.load(path, device=device)


BASELINES = ("zero_velocity", "constant_velocity", "damped_velocity")
"""The parameter-free baselines every table that scores positions shows (``shapecast evaluate``, ``shapecast demo``)."""


def baseline_predictor(name: str, data, device: str | torch.device = "cpu", fitted_on: str | Path | None = None) -> "Predictor":
    """A parameter-free model by name, for the representation and fps of ``data`` (an ``EvalData``);
    ``damped_velocity`` with its damping fitted to the train split of the store ``fitted_on``
    (default: ``data``'s own store)."""
    try:
        if model_class(name).trainable:
            raise InputError(f"model {name!r} must be trained: give its --checkpoint")
        if name == "damped_velocity":
            return damped_velocity_predictor(fitted_on or data.path, representation=data.representation.name, fps=data.fps, device=device)
        return Predictor.from_model(name, representation=data.representation.name, fps=data.fps, past_frames=2, device=device)
    except ValueError as e:
        raise InputError(str(e)) from None


def damped_velocity_predictor(store_path: str | Path, split: str = "train", representation: str | None = None, fps: float | None = None,
                              device: str | torch.device = "cpu") -> "Predictor":  # fmt: skip
    """The damped-velocity baseline (the physics floor alone) with its damping fitted to the
    ``split`` sequences of a packed store (``shapecast.models.floor.fit_steps``); representation
    and fps, when given, must be the store's (the data it will be scored on)."""
    from shapecast.data.store import Store
    from shapecast.models.floor import fit_steps

    with Store(store_path) as store:
        if representation is not None and store.representation != representation:
            raise InputError(f"damped_velocity fitted on {store.representation} motion cannot forecast {representation}", store_path)
        if fps is not None and abs(store.fps - fps) > 1e-6:
            raise InputError(f"damped_velocity fitted at {store.fps:g} fps cannot run at {fps:g} fps", store_path)
        sequences = [torch.as_tensor(store.features(n), dtype=torch.float32) for n in store.split(split)]
        predictor = Predictor.from_model("damped_velocity", representation=store.representation, fps=store.fps, device=device)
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
    range (``last_range_check`` holds the last result)."""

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
        return ForecastSteps(self.model, self.mean, self.std, self.rep, self.canonical_smpl, self.canonical_yaw, range_check, self.hold_dims, skeleton)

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
    def load(cls, path: str | Path | None = None, device: str | torch.device = "auto", range_check: bool = True) -> "Predictor":
        """A trained checkpoint (``None``: the bundled dct_mlp)."""
        path = bundled_checkpoint("dct_mlp") if path is None else Path(path)
        ckpt = load_checkpoint(path)
        m = ckpt["model"]
        try:
            model = build_model(m["name"], m["config"])
            model.load_state_dict(m["state"])
        except (ValueError, KeyError, RuntimeError, TypeError) as e:
            raise InputError(f"checkpoint model does not load: {str(e).splitlines()[0]}", path) from None
        data = ckpt["train_config"].get("data", {})
        return cls(
            model, ckpt["stats"]["mean"], ckpt["stats"]["std"], ckpt["representation"], ckpt["fps"],
            ckpt.get("actions", []), ckpt.get("loss_dims_ignored", []), device, str(path), ckpt["train_config"],
            bool(data.get("canonical_yaw", False)), range_check,  # checkpoints from before the option: False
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
    ) -> "Predictor":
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
            raise InputError(f"actions must be {batch} of: {', '.join(self.actions)} (got {unknown or len(names)})", self.source or None)
        if not all(names):
            warnings.warn(f"unlabelled motion: {self.model_name} was trained with action labels ({', '.join(self.actions)}); "
                          "it gets the no-action input (an all-zero one-hot)", stacklevel=4)  # fmt: skip
        return torch.tensor([self.actions.index(a) if a else -1 for a in names], device=self.device)

    @torch.no_grad()
    def predict_features(self, past, frames: int = 25, action: str | Sequence[str] | None = None):
        """past: (B, T_in, D) or (T_in, D) raw features (numpy or torch), T_in >= past_frames ->
        (B, frames, D) / (frames, D) raw predicted features, same array type (and device) as ``past``.
        A sampler gives its deterministic forecast (its mode, ``MotionModel.stochastic``)."""
        return self._forecast(past, frames, action)

    @torch.no_grad()
    def sample_features(self, past, frames: int = 25, k: int = 50, seed: int = 0, action: str | Sequence[str] | None = None):
        """Futures drawn by a sampler: past (B, T_in, D) or (T_in, D) raw -> (B, k, frames, D) /
        (k, frames, D) raw, the sample axis after the batch axis; the same seed draws the same
        futures (on the same device). Inputs go through what ``predict_features`` does to them,
        each sample's forecast likewise. A deterministic model has one future: InputError (the
        diversity protocol scores one as k copies of it, ``shapecast.evaluation.diversity.Copies``)."""
        if not self.model.stochastic:
            raise InputError(f"{self.model_name} is deterministic: it forecasts one future, it cannot draw samples "
                             "(train a sampler: model.name sampler, docs/diverse.md)", self.source or None)  # fmt: skip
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
            raise InputError(f"past must be (B, T, {self.rep.dim}) {self.representation} features, got {tuple(np.shape(past))}", self.source or None)
        if x.shape[1] < self.past_frames:
            raise InputError(f"{self.model_name} needs at least {self.past_frames} observed frames, got {x.shape[1]}", self.source or None)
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
                warnings.warn(self.last_range_check.note(), stacklevel=4)  # past torch.no_grad and predict_features to the caller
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

    def sample(self, motion: Motion | SkeletonMotion, frames: int = 25, k: int = 50, seed: int = 0, action: str | None = None) -> list:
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
            raise InputError(f"{type(motion).__name__} of a mocap rig, not motion a model reads (retarget it first: shapecast convert)",
                             motion.source or None)  # fmt: skip
        if kind != self.representation:
            raise InputError(f"this model predicts {self.representation} motion, the input is {kind}", motion.source or None)
        motion = resample(motion, self.fps)
        if motion.num_frames < self.past_frames:
            raise InputError(f"{self.model_name} needs at least {self.past_frames} observed frames at {self.fps:g} fps, "
                             f"the motion has {motion.num_frames}", motion.source or None)  # fmt: skip
        return motion

    def _action_of(self, motion: Motion | SkeletonMotion, action: str | None) -> str | None:
        return (motion.action or None) if self.actions and action is None else action
