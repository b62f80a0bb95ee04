"""The physics floor: a damped-velocity extrapolation of the last observed frames, which any model's
learned forecast is added to (``model.physics_floor: true``, ``MotionModel.forward``).

In the representation's own geometry, per group g of three columns (a joint's rotation, the root
translation, a joint's position), from the last two observed frames t-1, t:

- rotations on SO(3): the last frame-to-frame step W = R_{t-1}^T R_t (axis-angle w) applied again
  at each predicted frame, the k-th time scaled by a step factor c_k in [-1, 1]:
  R_{t+k} = R_t exp(s_k w), s_k = c_1 + ... + c_k. A damping d per frame is c_k = d^k: the k-th
  angle about a fixed axis is then the last one plus |w| (d + d^2 + ... + d^k). (R_t exp(s w) =
  exp(s R_t w) R_t: stepping in the body's frame or the parent's is the same.)
- translation and joint positions linearly: p_{t+k} = p_t + s_k (p_t - p_{t-1}).

c = 0 is zero-velocity, c = 1 constant velocity on SO(3); a negative c steps back, as joints that
swing to and fro (a walk's hips and knees) do on average a few hundred ms on. The factors are per
group and predicted frame for the first ``frames`` frames (later frames take the last one's);
``fit_steps`` fits them to training motion (per group and frame, least squares on the tangent space
at R_t), and inside a trained model they are learned further with the network. A model with the
floor adds the floor's increments to its own forecast in feature space, so with the network's
residual zeroed (its forecast the last observed frame) the forecast is exactly the extrapolation.
"""

from __future__ import annotations

import torch
from torch import nn

from shapecast.data.representation import Representation, get_representation
from shapecast.geometry.rotations import quat_conjugate, quat_product, quat_to_rotvec, rotvec_nearest, rotvec_to_quat

__all__ = [
    "FloorLayout",
    "PhysicsFloor",
    "floor_layout",
    "extrapolation_coefficients",
    "damped_extrapolation",
    "fit_steps",
    "damping_steps",
]

# Fitted step factors are kept inside (-1, 1) by this margin, so their atanh stays finite and learnable.
_STEP_MARGIN = 1e-3


class FloorLayout:
    """Which columns of a representation the floor moves how: ``rotation`` the axis-angle triples
    (joint-major, root first), ``linear`` the triples extrapolated linearly (root translation; every
    joint of a position layout), each one run of columns (first column, triples); groups are
    ordered rotations first."""

    def __init__(self, rep: Representation):
        rot = list(rep.rotation_dims)
        lin = list(rep.translation_dims) + (list(range(rep.dim)) if rep.is_positions else [])
        runs = [(cols[0] if cols else 0, len(cols) // 3) for cols in (rot, lin)]
        if any(cols != list(range(start, start + 3 * n)) for cols, (start, n) in zip((rot, lin), runs)) or sorted(
            rot + lin
        ) != list(range(rep.dim)):
            raise ValueError(
                f"{rep.name}: the physics floor needs every column in a run of rotation or position triples"
            )
        self.rep = rep
        self.rotation, self.linear = runs

    @property
    def groups(self) -> int:
        return self.rotation[1] + self.linear[1]

    def columns(self, features: torch.Tensor, run: tuple[int, int]) -> torch.Tensor:
        """(..., D) -> (..., n, 3) the triples of one run."""
        start, n = run
        return features[..., start : start + 3 * n].unflatten(-1, (n, 3))


def floor_layout(representation: str) -> FloorLayout:
    try:
        return FloorLayout(get_representation(representation))
    except KeyError as e:
        raise ValueError(f"the physics floor needs the model's representation: {e.args[0]}") from None


def damping_steps(damping: torch.Tensor | float, frames: int, groups: int) -> torch.Tensor:
    """A damping d per frame (scalar, or (frames, G)) -> the step factors c (frames, G), c_k = d_1 ... d_k."""
    d = torch.as_tensor(damping, dtype=torch.float32).expand(frames, groups)
    return torch.cumprod(d, dim=0)


def extrapolation_coefficients(steps: torch.Tensor, frames: int) -> torch.Tensor:
    """steps (K, G) step factors c per predicted frame and group -> s (frames, G), s_k = c_1 + ... + c_k,
    frames past K taking c_K."""
    rows = torch.arange(frames, device=steps.device).clamp(max=steps.shape[0] - 1)
    return torch.cumsum(steps[rows], dim=0)


def damped_extrapolation(past: torch.Tensor, coefficients: torch.Tensor, layout: FloorLayout) -> torch.Tensor:
    """past (B, T >= 2, D) raw features, coefficients (F, G) (``extrapolation_coefficients``) ->
    (B, F, D) raw: the damped extrapolation of the last two frames (module doc)."""
    n_rot = layout.rotation[1]
    coefficients = coefficients.to(past.dtype)[None, :, :, None]  # (1, F, G, 1)
    parts = []
    if n_rot:
        r = layout.columns(past[:, -2:], layout.rotation)  # (B, 2, R, 3)
        q = rotvec_to_quat(r)
        step = quat_product(quat_conjugate(q[:, 0]), q[:, 1])  # R_{t-1}^T R_t = (sin(a/2) n, cos(a/2))
        step = torch.where(step[..., 3:] < 0, -step, step)  # the shorter way round, a <= pi
        sin_half = step[..., :3].norm(dim=-1, keepdim=True)[:, None]  # (B, 1, R, 1)
        c = coefficients[:, :, :n_rot]
        phi = c * torch.atan2(sin_half, step[:, None, :, 3:])  # (B, F, R, 1): s a / 2
        # R_t exp(s a n) = cos(s a / 2) q_t + sin(s a / 2) q_t (n, 0), q_t (n, 0) orthogonal to q_t:
        # broadcasts instead of a quaternion chain per frame (the batch-1 forecast's cost).
        across = quat_product(q[:, 1], torch.cat([step[..., :3], torch.zeros_like(step[..., 3:])], dim=-1))[
            :, None
        ]  # sin(a/2) q_t (n, 0)
        ratio = torch.where(sin_half > 1e-12, torch.sin(phi) / sin_half.clamp_min(1e-12), c)
        turned = torch.cos(phi) * q[:, 1:] + ratio * across  # (B, F, R, 4)
        parts.append((layout.rotation[0], rotvec_nearest(quat_to_rotvec(turned), r[:, 1:]).flatten(-2)))
    if layout.linear[1]:
        p = layout.columns(past[:, -2:], layout.linear)  # (B, 2, L, 3)
        parts.append((layout.linear[0], (p[:, 1:] + coefficients[:, :, n_rot:] * (p[:, 1:] - p[:, :1])).flatten(-2)))
    return torch.cat([x for _, x in sorted(parts, key=lambda part: part[0])], dim=-1)


class PhysicsFloor(nn.Module):
    """The floor of one model: its step factors (``steps`` (frames, G), learned), and the
    normalisation (mean, std (D,)) of the features the model reads, set by the trainer
    (``set_normalisation``) and saved with the weights."""

    def __init__(self, representation: str, frames: int):
        super().__init__()
        if frames < 1:
            raise ValueError(f"floor_frames must be >= 1, got {frames}")
        self.layout = floor_layout(representation)
        dim = self.layout.rep.dim
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        # Stored as atanh(c), so any value learned stays a step factor in (-1, 1). Until fitted
        # (``set_steps``): a velocity that halves every frame, c_k = 0.5^k.
        self.step_atanh = nn.Parameter(torch.atanh(damping_steps(0.5, frames, self.layout.groups)))

    @property
    def steps(self) -> torch.Tensor:
        """(frames, G) the step factor c per predicted frame and group (rotations first, ``FloorLayout``)."""
        return torch.tanh(self.step_atanh)

    @torch.no_grad()
    def set_steps(self, steps: torch.Tensor) -> None:
        """steps (frames, G) in [-1, 1] (``fit_steps``, ``damping_steps``), kept inside (-1, 1) by a small margin."""
        c = torch.as_tensor(steps, dtype=self.step_atanh.dtype).clamp(-1 + _STEP_MARGIN, 1 - _STEP_MARGIN)
        self.step_atanh.copy_(torch.atanh(c).expand_as(self.step_atanh).to(self.step_atanh.device))

    @torch.no_grad()
    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """mean, std (D,): the normalisation of the features the model reads and writes."""
        self.mean.copy_(torch.as_tensor(mean, dtype=self.mean.dtype))
        self.std.copy_(torch.as_tensor(std, dtype=self.std.dtype))

    def extrapolate(self, past: torch.Tensor, frames: int) -> torch.Tensor:
        """past (B, T >= 2, D) raw -> (B, frames, D) raw: the damped extrapolation."""
        return damped_extrapolation(past, extrapolation_coefficients(self.steps, frames), self.layout)

    def increments(self, past: torch.Tensor, frames: int) -> torch.Tensor:
        """past (B, T >= 2, D) normalised -> (B, frames, D) normalised: each predicted frame of the
        extrapolation minus the last observed frame."""
        mean, std = self.mean.to(past), self.std.to(past)
        raw = past[:, -2:] * std + mean
        return (self.extrapolate(raw, frames) - raw[:, -1:]) / std


def _tangent_steps(window: torch.Tensor, layout: FloorLayout) -> tuple[torch.Tensor, torch.Tensor]:
    """window (N, 2 + K, D) raw, frames t-1, t, t+1 .. t+K -> (w (N, G, 3) the last step, y (N, K, G, 3)
    each future frame's offset from frame t), in the tangent space at frame t (rotations: R_t^T R)."""
    q = rotvec_to_quat(layout.columns(window, layout.rotation))  # (N, 2 + K, R, 4)
    local = quat_to_rotvec(quat_product(quat_conjugate(q[:, 1:2]), q))  # R_t^T R_s for s = t-1 .. t+K
    p = layout.columns(window, layout.linear)
    offsets = torch.cat([local, p - p[:, 1:2]], dim=2)  # (N, 2 + K, G, 3)
    return -offsets[:, 0], offsets[:, 2:]


def fit_steps(sequences: list[torch.Tensor], representation: str, frames: int, stride: int = 1) -> torch.Tensor:
    """The step factors (frames, G) that best extrapolate ``sequences`` (each (T, D) raw training
    motion), over every window of 2 + frames frames at ``stride``: per group and predicted frame k
    the least-squares coefficient s_k = sum <w, y_k> / sum |w|^2 of the offset y_k from the last
    observed frame on the last step w (tangent space at the last observed frame), as step factors
    c_k = s_k - s_{k-1} within [-1, 1]. Deterministic; groups that never move (or by float noise
    only) get c = 0."""
    layout = floor_layout(representation)
    wy = torch.zeros(frames, layout.groups, dtype=torch.float64)
    ww = torch.zeros(layout.groups, dtype=torch.float64)
    span = frames + 2
    for seq in sequences:
        seq = torch.as_tensor(seq, dtype=torch.float64)
        if seq.shape[0] < span:
            continue
        windows = seq.unfold(0, span, stride).permute(0, 2, 1)  # (N, span, D)
        for chunk in windows.split(2048):
            w, y = _tangent_steps(chunk, layout)
            wy += torch.einsum("ngc,nkgc->kg", w, y)
            ww += w.square().sum((0, 2))
    if not (ww > 0).any():
        raise ValueError(f"no sequence of at least {span} frames that moves: nothing to fit the floor to")
    # A group whose steps are float noise next to the others' (a joint the data holds still) gets 0.
    moving = ww > 1e-8 * ww.max()
    s = torch.where(moving, wy / ww.clamp_min(1e-300), 0.0)  # (frames, G)
    return torch.diff(s, dim=0, prepend=torch.zeros(1, layout.groups, dtype=s.dtype)).clamp(-1.0, 1.0).float()
