"""The steps of a forecast around the network (``ForecastSteps``), written once: ``Predictor`` runs
them, the ONNX export traces them (``forecast.onnx_export``), and their compiled twin
``forecast.steps_numba`` runs them per frame for the ``Forecaster`` (held equal by
tests/test_forecast_steps_numba.py; the constants both read are defined here).

Robust inputs (docs/models.md): a model trained on canonical SMPL poses (retargeted mocap, the
bundled sample) sees every input brought to that form first (``canonical_smpl_poses``: an AMASS
or video fit's own bone twists and spine split become the retargeter's), and its forecast is put
back onto the input's own form: each joint keeps the offset it had from canonical at the last
observed frame, so the forecast starts exactly where the input ends. A model trained with
``data.canonical_yaw`` sees each input turned about the vertical so that its last observed frame faces
heading 0, and its forecast is turned back. The range check (smpl72, ``range_check=True``) scores the
observed poses with the bundled pose prior and blends the forecast, where they are out of the range
of real poses, towards the model's physics floor (its damped-velocity extrapolation; zero-velocity
for a model without the floor) (``RangeCheck``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from torch import nn

from shapecast.body.pose_prior import PosePrior
from shapecast.body.smpl import SMPL_PARENTS
from shapecast.data.augment import canonical_yaw, rotate_yaw
from shapecast.geometry.rotations import (
    quat_conjugate,
    quat_product,
    quat_to_rotvec,
    rotmat_to_quat,
    rotvec_slerp,
    rotvec_to_quat,
    rotvec_to_rotmat,
)
from shapecast.models.base import MotionModel
from shapecast.retarget.core import canonical_smpl_poses, locals_to_globals

__all__ = ["ForecastSteps", "RangeCheck", "RANGE_NLL_THRESHOLD", "RANGE_NLL_RAMP"]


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
        return (
            f"{n} of {len(self.weight)} input(s) outside the pose prior's range (median nll "
            f"{float(self.median_nll.max()):.1f} > {self.threshold:.1f} nats): forecast blended towards "
            f"{self.fallback}, weight up to {float(self.weight.max()):.2f}"
        )


@lru_cache(maxsize=4)
def _bundled_prior_nll(device: torch.device) -> Callable[[torch.Tensor], torch.Tensor]:
    return PosePrior.load().nll_function(device)


def _onto_input_form(pred: torch.Tensor, canon_last: torch.Tensor, input_last: torch.Tensor) -> torch.Tensor:
    """A forecast in canonical form (B, F, 72) -> the input's form: each joint's global rotation G_j
    times the constant offset O_j = G_canonical^T G_input of the last observed frame (B, 72 each).
    Its local rotation is then O_parent^T L_j O_j (the root's L_0 O_0): no FK of the forecast's
    frames; composed as quaternions, as matrices back to rotvecs (a branch per rotation) cost
    more than the rest together (50 futures of 50 frames: 61 -> 22 ms on one core)."""

    def glob(f: torch.Tensor) -> torch.Tensor:
        return locals_to_globals(rotvec_to_rotmat(f.reshape(*f.shape[:-1], 24, 3)), SMPL_PARENTS)

    offset = rotmat_to_quat(glob(canon_last).transpose(-1, -2) @ glob(input_last))[:, None]  # (B, 1, 24, 4)
    local = quat_product(rotvec_to_quat(pred.reshape(*pred.shape[:-1], 24, 3)), offset)  # (B, F, 24, 4)
    parents = quat_conjugate(offset[:, :, list(SMPL_PARENTS[1:])])
    local = torch.cat([local[:, :, :1], quat_product(parents, local[:, :, 1:])], dim=2)
    return quat_to_rotvec(local).reshape(pred.shape).to(pred.dtype)


class ForecastSteps(nn.Module):
    """The steps of a forecast around the network, the one place they are written: ``Predictor``
    runs them and ``forecast.onnx_export`` exports ``forward`` as its graph.

    ``observe``: past (B, T, D) raw float32 -> (canon, normalised, yaw): canonical SMPL poses
    (canonical_smpl), turned to heading 0 at the last frame (canonical_yaw; yaw (B,), else None),
    normalised. The network runs on ``normalised``. ``range_weight``: the range check of canon.
    ``finish``: the network's output (B, F, D) normalised -> raw: denormalised, yaw turned back,
    blended by ``weight`` (B,) (None: not blended) towards the fallback (``fallback``: the model's
    damped extrapolation of canon, or zero-velocity), put back onto the input's own form, held
    columns copied from the last observed frame. ``skeleton``: SMPL's, made beforehand for tracing
    (None: ``canonical_smpl_poses`` makes it per call)."""

    def __init__(
        self,
        model: MotionModel,
        mean: torch.Tensor,
        std: torch.Tensor,
        rep,
        canonical_smpl: bool = False,
        canonical_yaw: bool = False,
        range_check: bool = False,
        hold_dims: Sequence[int] = (),
        skeleton=None,
    ):
        super().__init__()
        self.model = model  # a submodule: its weights become an exported graph's initialisers
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.rep = rep
        self.canonical_smpl, self.canonical_yaw, self.range_check = canonical_smpl, canonical_yaw, range_check
        self.hold_dims = list(hold_dims)
        self.skeleton = skeleton

    def observe(self, past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        canon = (
            canonical_smpl_poses(past.reshape(*past.shape[:2], 24, 3), skeleton=self.skeleton).reshape(past.shape)
            if self.canonical_smpl
            else past
        )
        seen, yaw = canonical_yaw(canon, self.rep) if self.canonical_yaw else (canon, None)
        return canon, (seen - self.mean) / self.std, yaw

    def range_weight(self, canon: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """canon (B, T, 72) -> median nll (B,) nats of its frames under the bundled pose prior, and the
        fallback's weight (B,) (``RANGE_NLL_THRESHOLD``, ``RANGE_NLL_RAMP``)."""
        frame_nll = _bundled_prior_nll(canon.device)(canon.reshape(*canon.shape[:2], 24, 3))  # (B, T)
        # torch's median (the lower middle value) by a sort: ONNX has no median operator.
        nll = frame_nll.sort(dim=1).values[:, (frame_nll.shape[1] - 1) // 2]
        return nll, ((nll - RANGE_NLL_THRESHOLD) / RANGE_NLL_RAMP).clamp(0.0, 1.0)

    def finish(
        self,
        pred: torch.Tensor,
        past: torch.Tensor,
        canon: torch.Tensor,
        yaw: torch.Tensor | None,
        weight: torch.Tensor | None,
    ) -> torch.Tensor:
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
        blended = torch.where(
            (w > 0)[..., None], rotvec_slerp(a, b, w), a
        )  # weight 0 keeps the model's numbers exactly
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
