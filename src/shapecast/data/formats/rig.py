"""``RigMotion``: motion of any mocap rig as a skeleton plus per-frame local joint rotations.

The common form the BVH and ASF/AMC readers (and the CMU exponential-map text) produce, and
the input of ``shapecast.retarget``. Rotations follow shapecast's column-vector convention (see
``shapecast.geometry.skeleton``); offsets and root positions are in metres, in the rig's own
world axes, whose up axis is ``up_axis`` (``"y"``, ``"z"``, ``"-y"`` ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton

__all__ = ["RigMotion", "AXES", "axis_rotmats", "euler_rotmats_deg"]

AXES = {"x": 0, "y": 1, "z": 2}
# No body part is this long in any length unit read right; past it the retargeter's geometry overflows.
MAX_OFFSET_M = 1e3


def axis_rotmats(axis: str, angles_rad: torch.Tensor) -> torch.Tensor:
    """(...,) angles about ``axis`` (x, y or z) -> (..., 3, 3) rotations (right-handed)."""
    c, s = torch.cos(angles_rad), torch.sin(angles_rad)
    one, zero = torch.ones_like(c), torch.zeros_like(c)
    rows = {
        "x": ((one, zero, zero), (zero, c, -s), (zero, s, c)),
        "y": ((c, zero, s), (zero, one, zero), (-s, zero, c)),
        "z": ((c, -s, zero), (s, c, zero), (zero, zero, one)),
    }[axis.lower()]
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def euler_rotmats_deg(order: str, angles_deg: torch.Tensor) -> torch.Tensor:
    """Rotations from Euler angles in degrees: ``order`` like "ZYX" (any length), angles (..., len(order));
    R = R_order[0] @ R_order[1] @ ... (the BVH channel convention: the first listed turns outermost)."""
    angles = torch.deg2rad(torch.as_tensor(angles_deg, dtype=torch.float64))
    out = torch.eye(3, dtype=angles.dtype, device=angles.device).expand(*angles.shape[:-1], 3, 3)
    for i, axis in enumerate(order):
        out = out @ axis_rotmats(axis, angles[..., i])
    return out


@dataclass(frozen=True, eq=False)
class RigMotion:
    """skeleton: the rig (offsets in metres); local_rotmats: (T, J, 3, 3) float64;
    root_position_m: (T, 3) position of the root joint's rest-offset origin (the root joint sits at
    ``root_position_m + skeleton.offsets_m[0]``); fps > 0; up_axis: the rig world's up direction."""

    skeleton: Skeleton
    local_rotmats: torch.Tensor
    root_position_m: torch.Tensor
    fps: float
    up_axis: str = "y"
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        rot = torch.as_tensor(self.local_rotmats, dtype=torch.float64)
        pos = torch.as_tensor(self.root_position_m, dtype=torch.float64)
        j = self.skeleton.num_joints
        if rot.ndim != 4 or rot.shape[1:] != (j, 3, 3):
            raise InputError(f"rotations must be (T, {j}, 3, 3), got {tuple(rot.shape)}", self.source or None)
        if rot.shape[0] < 1:
            raise InputError("motion has no frames", self.source or None)
        if pos.shape != (rot.shape[0], 3):
            raise InputError(f"root positions must be ({rot.shape[0]}, 3), got {tuple(pos.shape)}", self.source or None)
        if not (torch.isfinite(rot).all() and torch.isfinite(pos).all()):
            raise InputError("motion contains NaN or Inf", self.source or None)
        if not np.isfinite(self.skeleton.offsets_m).all():
            raise InputError("skeleton offsets contain NaN or Inf", self.source or None)
        longest = float(np.abs(self.skeleton.offsets_m).max(initial=0.0))
        if longest > MAX_OFFSET_M:
            raise InputError(f"a skeleton offset of {longest:.3g} m: no body is that large (is the length unit right?)", self.source or None)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"frame rate must be > 0, got {self.fps}", self.source or None)
        up = self.up_axis.strip().lower()
        if up.lstrip("+-") not in AXES:
            raise InputError(f"up axis must be one of x, y, z (optionally signed), got {self.up_axis!r}", self.source or None)
        object.__setattr__(self, "local_rotmats", rot)
        object.__setattr__(self, "root_position_m", pos)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "up_axis", up)

    @property
    def num_frames(self) -> int:
        return self.local_rotmats.shape[0]

    def forward(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Global rotations (T, J, 3, 3) and joint positions (T, J, 3) in metres, rig axes."""
        return self.skeleton.forward(self.local_rotmats, self.root_position_m)

    def rescaled(self, factor: float) -> "RigMotion":
        """The same motion with every length (offsets, root positions) multiplied by ``factor``."""
        sk = self.skeleton
        skeleton = Skeleton(sk.name, sk.joint_names, sk.parents, sk.offsets_m * factor, dict(sk.meta))
        meta = dict(self.meta)
        if "file_unit_m" in meta:
            meta["file_unit_m"] = meta["file_unit_m"] * factor
        return RigMotion(skeleton, self.local_rotmats, self.root_position_m * factor, self.fps, self.up_axis, self.source, meta)

    def slice(self, start: int, stop: int | None = None) -> "RigMotion":
        return RigMotion(
            self.skeleton, self.local_rotmats[start:stop], self.root_position_m[start:stop], self.fps, self.up_axis, self.source, dict(self.meta)
        )
