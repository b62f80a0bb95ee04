"""Pure functions on raw (un-normalised) feature windows: left/right mirroring, playback speed and
root-yaw canonicalisation, plus ``Augmentation``, the training-time settings that use them.

- ``mirror_features``: the mirror image of a motion in the body's left/right plane. Left/right
  joint pairs come from the skeleton's joint names (``left_hip``/``right_hip``, ``LeftUpLeg``,
  ``L_Wrist_End``, CMU's ``lfemur``); the mirror axis is the rest-skeleton axis along which the
  pairs lie apart (x for all three built-in skeletons). Reflecting a rotation R by M = diag(-1, 1, 1)
  gives M R M, whose axis-angle is (a, -b, -c) for R's (a, b, c): M exp([w]) M = exp([-M w]) since
  -M is a rotation. The same holds for the row-vector files (their matrix is the transpose), and
  translation columns flip their x value; joint positions (``h36m_joints66``, ...) swap with their
  twin joint and flip x.
- ``change_speed`` / ``sample_frames``: a motion at fractional frame positions, rotations by slerp
  between the two neighbouring frames, translation linearly; whole positions are copied exactly.
- ``canonical_yaw`` / ``rotate_yaw``: every frame of a sequence rotated about the vertical axis so
  that one frame's root heading (the root's forward +Z direction projected on the ground) is zero.
  smpl72 only: its world is Y up, facing +Z (``data.motion``). The h36m99 / cmu117 files' world
  axes are not pinned down in this project, and their translation columns would have to turn too.
- ``capture_rate_positions``: where the frames of a motion captured at another rate, then
  resampled to the store's (as ``Predictor`` resamples a 30 or 10 fps source), come from.
- ``rotation_noise``: each joint of each frame turned by its own small random rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import torch

from shapecast.data.representation import Representation, get_representation
from shapecast.geometry.rotations import (
    quat_product,
    quat_to_rotvec,
    rotmat_to_rotvec,
    rotvec_nearest,
    rotvec_slerp,
    rotvec_to_quat,
    rotvec_to_rotmat,
)

__all__ = [
    "Augmentation",
    "mirror_columns",
    "mirror_features",
    "sample_frames",
    "blend_frames",
    "change_speed",
    "capture_rate_positions",
    "rotation_noise",
    "heading",
    "rotate_yaw",
    "canonical_yaw",
]


@dataclass(frozen=True)
class Augmentation:
    """Random changes to training windows, drawn per window from the batch's generator.

    time_reversal: flip half the windows in time (siMLPe); mirror: probability of the left/right
    mirror image; speed: (slowest, fastest) playback factor, drawn log-uniformly (as likely
    slower as faster), or None. betas_spread: each window's body shape (SMPL betas, so its bone
    lengths) drawn around its sequence's, a normal of this std per coefficient (SMPL's shape space
    has unit variance across people). rates: capture rates (fps), one drawn per window: the
    window is the motion as captured at that rate and resampled to the store's
    (``capture_rate_positions``; a rate at or above the store's leaves it as it is), or None.
    observed_noise_deg: RMS angle of an independent random rotation on every joint of every
    observed frame (``rotation_noise``; the supervised frames stay clean); observed_noise_share:
    the share of windows that get it (the others stay clean, so a model can tell clean input from
    noisy and trust the clean one)."""

    time_reversal: bool = False
    mirror: float = 0.0
    speed: tuple[float, float] | None = None
    betas_spread: float = 0.0
    rates: tuple[float, ...] | None = None
    observed_noise_deg: float = 0.0
    observed_noise_share: float = 1.0

    def __post_init__(self):
        if not 0.0 <= self.mirror <= 1.0:
            raise ValueError(f"mirror is a probability in [0, 1], got {self.mirror}")
        if self.speed is not None and not (len(self.speed) == 2 and 0 < self.speed[0] <= self.speed[1]):
            raise ValueError(f"speed must be [slowest, fastest] with 0 < slowest <= fastest, got {self.speed}")
        if not self.betas_spread >= 0:
            raise ValueError(f"betas_spread must be >= 0, got {self.betas_spread}")
        if self.rates is not None and not (len(self.rates) >= 1 and all(r > 0 for r in self.rates)):
            raise ValueError(f"rates must be a list of frame rates > 0, got {list(self.rates)}")
        if not self.observed_noise_deg >= 0:
            raise ValueError(f"observed_noise_deg must be >= 0, got {self.observed_noise_deg}")
        if not 0.0 <= self.observed_noise_share <= 1.0:
            raise ValueError(f"observed_noise_share is a probability in [0, 1], got {self.observed_noise_share}")

    @property
    def in_rotation_space(self) -> bool:
        """The options that act on the raw frames (not on normalised ones)."""
        return self.mirror > 0 or self.speed is not None or self.rates is not None or self.observed_noise_deg > 0


# --- mirroring ----------------------------------------------------------------------------------
_SIDE_WORDS = (("left_", "right_"), ("Left", "Right"), ("L_", "R_"))


def _twin(name: str, names: tuple[str, ...]) -> str:
    """The other side's joint of ``name`` (``name`` itself for a joint on the midline)."""
    for a, b in _SIDE_WORDS:
        for x, y in ((a, b), (b, a)):
            if x in name and name.replace(x, y, 1) in names:
                return name.replace(x, y, 1)
    # CMU's one-letter prefixes (lfemur / rfemur); lowerback has no "rowerback" and stays single.
    if name[:1] in ("l", "r") and ("r" if name[0] == "l" else "l") + name[1:] in names:
        return ("r" if name[0] == "l" else "l") + name[1:]
    return name


@cache
def mirror_columns(rep_name: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The mirror as a column permutation and signs: mirrored[..., j] = features[..., source[j]] * sign[j].

    -> source (D,) int64, sign (D,) float32. Raises ValueError for a skeleton whose left/right
    pairs do not form a mirror-symmetric tree."""
    rep = get_representation(rep_name)
    skeleton = rep.skeleton()
    names = skeleton.joint_names
    twin = [names.index(_twin(n, names)) for n in names]
    for j, p in enumerate(skeleton.parents):
        if twin[twin[j]] != j or (p >= 0 and skeleton.parents[twin[j]] != twin[p]):
            raise ValueError(f"{rep_name}: joints {names[j]} / {names[twin[j]]} do not mirror cleanly")
    pairs = [j for j in range(len(names)) if twin[j] > j]
    if not pairs:
        raise ValueError(f"{rep_name}: no left/right joint pairs in the skeleton's names")
    rest = torch.as_tensor(skeleton.rest_positions_m())
    # The left/right axis: along it the paired joints lie furthest apart at rest.
    axis = int((rest[pairs] - rest[[twin[j] for j in pairs]]).abs().sum(0).argmax())
    source = torch.arange(rep.dim)
    sign = torch.ones(rep.dim)
    # A rotation keeps its component along the axis and flips the others; a position the reverse.
    flip = torch.tensor([(-1.0 if c != axis else 1.0) * (-1.0 if rep.is_positions else 1.0) for c in range(3)])
    for j in range(rep.num_joints):
        cols = rep.rotation_start + 3 * j + torch.arange(3)
        source[cols] = rep.rotation_start + 3 * twin[j] + torch.arange(3)
        sign[cols] = flip
    if rep.translation_dims:
        sign[rep.translation_dims[axis]] = -1.0
    return source, sign


def mirror_features(features: torch.Tensor, rep: Representation) -> torch.Tensor:
    """(..., D) -> (..., D) the left/right mirror image (see the module doc); its own inverse."""
    rep.check(features)
    source, sign = mirror_columns(rep.name)
    return features[..., source.to(features.device)] * sign.to(features.device, features.dtype)


# --- speed --------------------------------------------------------------------------------------
def sample_frames(table: torch.Tensor, positions: torch.Tensor, rep: Representation) -> torch.Tensor:
    """table (N, D) frames, positions (...) fractional row indices in [0, N - 1] -> (..., D).

    Rotation columns by slerp between rows floor(p) and floor(p) + 1, the rest linearly; rows at
    whole positions are copied exactly."""
    lower = positions.floor().long().clamp(0, table.shape[0] - 1)
    upper = (lower + 1).clamp(max=table.shape[0] - 1)
    return blend_frames(table[lower], table[upper], (positions - lower).to(table.dtype), rep)


def blend_frames(a: torch.Tensor, b: torch.Tensor, weight: torch.Tensor, rep: Representation) -> torch.Tensor:
    """a, b (..., D) frames, weight (...) in [0, 1] -> (..., D): rotation columns by slerp from a
    to b, the rest linearly; where the weight is 0, a exactly."""
    out = a + weight[..., None] * (b - a)
    if not rep.rotation_dims:  # joint positions: linear is all
        return torch.where((weight == 0)[..., None], a, out)
    rot = slice(rep.rotation_start, rep.rotation_start + 3 * rep.num_joints)
    shape = (*weight.shape, rep.num_joints, 3)
    slerped = rotvec_slerp(a[..., rot].reshape(shape), b[..., rot].reshape(shape), weight[..., None].expand(shape[:-1]))
    out[..., rot] = slerped.reshape(*weight.shape, -1)
    return torch.where((weight == 0)[..., None], a, out)


def change_speed(
    features: torch.Tensor, factor: torch.Tensor | float, frames: int, rep: Representation
) -> torch.Tensor:
    """features (..., T, D), factor (...) -> (..., frames, D): frame t is the input at time factor * t
    (in input frames); factor 2 keeps every other frame, 1 the first ``frames`` frames.

    Needs factor * (frames - 1) <= T - 1."""
    rep.check(features)
    t = features.shape[-2]
    factor = torch.as_tensor(factor, dtype=torch.float64, device=features.device)
    if bool((factor * (frames - 1) > t - 1 + 1e-9).any()):
        raise ValueError(
            f"{frames} frames at speed {float(factor.max()):g} need {float(factor.max()) * (frames - 1) + 1:g} input "
            f"frames, got {t}"
        )
    batch = features.shape[:-2]
    first = torch.arange(batch.numel(), device=features.device).reshape(batch) * t  # each sequence's first row
    positions = first[..., None] + factor[..., None] * torch.arange(frames, device=features.device)
    return sample_frames(features.reshape(-1, rep.dim), positions, rep)


# --- capture rate -------------------------------------------------------------------------------
def capture_rate_positions(
    positions: torch.Tensor, rate: torch.Tensor, fps: float, phase: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Where the frames of a motion captured at ``rate`` and resampled to ``fps`` come from.

    positions (B, F) fractional frames (at ``fps``) of a window; rate (B,) capture rates (fps),
    phase (B,) in [0, 1): the capture's first frame, in capture frames after the sequence's start
    -> (first (B, F), second (B, F) the positions at ``fps`` of the two captured frames around each
    frame, weight (B, F) of the second): resampling interpolates between the captured frames, each
    of which samples the motion at its own time. The positions are not clipped to the sequence."""
    scale = (rate.double() / fps)[:, None]  # capture frames per store frame
    q = positions.double() * scale - phase.double()[:, None]
    lower = q.floor()
    return (lower + phase[:, None]) / scale, (lower + 1 + phase[:, None]) / scale, q - lower


# --- noise --------------------------------------------------------------------------------------
def rotation_noise(rotvecs: torch.Tensor, rms_deg: float, gen: torch.Generator | None = None) -> torch.Tensor:
    """rotvecs (..., 3) -> each rotation R turned to R exp(e), e ~ N(0, s^2 I) with 3 s^2 = rms^2
    (the RMS angle of the turns ``rms_deg`` degrees), drawn from ``gen``; written in the chart of
    the input (``rotvec_nearest``)."""
    sigma = math.radians(rms_deg) / math.sqrt(3.0)
    e = torch.randn(rotvecs.shape, generator=gen, device=rotvecs.device, dtype=rotvecs.dtype) * sigma
    turned = quat_to_rotvec(quat_product(rotvec_to_quat(rotvecs), rotvec_to_quat(e)))
    return rotvec_nearest(turned, rotvecs)


# --- heading ------------------------------------------------------------------------------------
def _check_yaw_rep(rep: Representation) -> None:
    if rep.name != "smpl72":
        raise ValueError(f"root-yaw canonicalisation is implemented for smpl72 (Y-up world) only, not {rep.name}")


def heading(features: torch.Tensor, rep: Representation) -> torch.Tensor:
    """(..., D) -> (...) yaw about +Y (radians) of the root's forward (+Z) direction: atan2(f_x, f_z)."""
    _check_yaw_rep(rep)
    root = rotvec_to_rotmat(features[..., list(rep.root_orientation_dims)])
    return torch.atan2(root[..., 0, 2], root[..., 2, 2])


def rotate_yaw(features: torch.Tensor, yaw: torch.Tensor, rep: Representation) -> torch.Tensor:
    """features (..., T, D), yaw (...) radians -> every frame turned by yaw about +Y (R_root -> R_y R_root)."""
    _check_yaw_rep(rep)
    dims = list(rep.root_orientation_dims)
    axis = torch.zeros(*yaw.shape, 3, dtype=features.dtype, device=features.device)
    axis[..., 1] = yaw
    turned = rotvec_to_rotmat(axis)[..., None, :, :] @ rotvec_to_rotmat(features[..., dims])
    out = features.clone()
    out[..., dims] = rotmat_to_rotvec(turned)
    return out


def canonical_yaw(features: torch.Tensor, rep: Representation, frame: int = -1) -> tuple[torch.Tensor, torch.Tensor]:
    """features (..., T, D) -> (canonical (..., T, D), yaw (...)): every frame turned by -yaw so that
    frame ``frame`` faces heading 0; ``rotate_yaw(canonical, yaw, rep)`` undoes it (also for a
    forecast made from the canonical frames)."""
    yaw = heading(features[..., frame, :], rep)
    return rotate_yaw(features, -yaw, rep), yaw
