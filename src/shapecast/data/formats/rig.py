"""Rotations of mocap rigs from their files' angles: the helpers the BVH and ASF/AMC readers share
to build a ``shapecast.data.motion.RigMotion`` (column-vector convention, see
``shapecast.geometry.skeleton``)."""

from __future__ import annotations

import torch

__all__ = ["axis_rotmats", "euler_rotmats_deg"]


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
