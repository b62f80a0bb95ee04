"""Rotation conversions, batched over any leading dimensions, differentiable, on any device.

Names say the representation: ``rotvec`` is axis-angle (= exponential map) in radians (..., 3);
``rotmat`` a rotation matrix (..., 3, 3) acting on column vectors; ``quat`` a unit quaternion in
XYZW order (..., 4), as roma and scipy use; ``sixd`` the 6D representation of Zhou et al. 2019
(..., 6): the first two columns of the matrix, column after column.

The general conversions are roma's; this module adds the 6D representation and the Euler
conversion of the motion-prediction protocol, which must be reproduced exactly. The three
quaternion functions every forecast runs (the physics floor: ``rotvec_to_quat``,
``quat_to_rotvec``, ``quat_product``) are written here in plain torch: roma's import loads
torch._dynamo (1.3 s of the live cold start's 5 s, docs/performance.md "Live"); the tests hold
them to scipy and to roma.
"""

from __future__ import annotations

import math

import torch

__all__ = [
    "rotvec_to_rotmat",
    "rotmat_to_rotvec",
    "rotvec_to_quat",
    "quat_to_rotvec",
    "rotmat_to_quat",
    "quat_to_rotmat",
    "quat_product",
    "quat_conjugate",
    "rotmat_to_sixd",
    "sixd_to_rotmat",
    "rotvec_to_sixd",
    "sixd_to_rotvec",
    "rotmat_to_euler_protocol",
    "rotvec_to_euler_protocol",
    "quat_slerp",
    "rotvec_slerp",
    "rotvec_nearest",
]


def _roma():
    import roma  # imported when a rotation is first asked for: its import loads torch._dynamo (~1.5 s)

    return roma


def rotvec_to_rotmat(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3) rotation matrix (Rodrigues)."""
    return _roma().rotvec_to_rotmat(rotvec)


def rotmat_to_rotvec(rotmat: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) axis-angle with angle in [0, pi]."""
    return _roma().rotmat_to_rotvec(rotmat)


def rotvec_to_quat(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 4) unit quaternion, XYZW."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    small = angle < 1e-3
    safe = torch.where(small, torch.ones_like(angle), angle)  # no 0/0 in the unused branch's gradient
    # sin(a/2)/a, by its Taylor series near 0 (error < 1e-14 there)
    scale = torch.where(small, 0.5 - angle.square() / 48.0, torch.sin(0.5 * safe) / safe)
    return torch.cat([rotvec * scale, torch.cos(0.5 * angle)], dim=-1)


def quat_to_rotvec(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternion XYZW -> (..., 3) axis-angle, angle in [0, pi]."""
    quat = torch.where(quat[..., 3:] < 0, -quat, quat)  # q and -q: the same rotation; w >= 0 gives angle <= pi
    xyz, w = quat[..., :3], quat[..., 3:]
    s = xyz.norm(dim=-1, keepdim=True)
    small = s < 1e-3
    safe = torch.where(small, torch.ones_like(s), s)
    # angle / sin(angle/2) with angle = 2 atan2(s, w); near s = 0 its series 2/w (1 - s^2 / (3 w^2))
    scale = torch.where(small, 2.0 / w * (1.0 - s.square() / (3.0 * w.square())), 2.0 * torch.atan2(safe, w) / safe)
    return xyz * scale


def rotmat_to_quat(rotmat: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 4) unit quaternion XYZW."""
    return _roma().rotmat_to_unitquat(rotmat)


def quat_to_rotmat(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternion XYZW -> (..., 3, 3)."""
    return _roma().unitquat_to_rotmat(quat)


def quat_product(p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """(..., 4), (..., 4) XYZW, broadcast -> (..., 4): the rotation q, then p (as rotmat(p) @ rotmat(q))."""
    pv, pw, qv, qw = p[..., :3], p[..., 3:], q[..., :3], q[..., 3:]
    pv, qv = torch.broadcast_tensors(pv, qv)
    return torch.cat([pw * qv + qw * pv + torch.linalg.cross(pv, qv), pw * qw - (pv * qv).sum(-1, keepdim=True)], -1)


def quat_conjugate(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) XYZW -> (..., 4): of a unit quaternion, the inverse rotation."""
    return torch.cat([-quat[..., :3], quat[..., 3:]], dim=-1)


def rotmat_to_sixd(rotmat: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): first column then second column."""
    return torch.cat([rotmat[..., :, 0], rotmat[..., :, 1]], dim=-1)


def sixd_to_rotmat(sixd: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt; any non-degenerate input maps to a rotation."""
    columns = torch.stack([sixd[..., :3], sixd[..., 3:]], dim=-1)  # (..., 3, 2)
    return _roma().special_gramschmidt(columns)


def rotvec_to_sixd(rotvec: torch.Tensor) -> torch.Tensor:
    return rotmat_to_sixd(rotvec_to_rotmat(rotvec))


def sixd_to_rotvec(sixd: torch.Tensor) -> torch.Tensor:
    return rotmat_to_rotvec(sixd_to_rotmat(sixd))


def rotmat_to_euler_protocol(rotmat: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) Euler angles of the motion-prediction protocol (Slabaugh).

    Exactly the conversion behind the published Human3.6M Euler errors:
    E2 = -asin(R[0,2]), E1 = atan2(R[1,2]/cos E2, R[2,2]/cos E2), E3 = atan2(R[0,1]/cos E2,
    R[0,0]/cos E2); when R[0,2] is exactly +-1 (gimbal lock), E3 = 0, E2 = -+pi/2 and
    E1 = atan2(R[0,1], R[0,2]) (plus E3, which is 0). Returns (E1, E2, E3).
    """
    r02 = rotmat[..., 0, 2]
    locked_neg = r02 == -1
    locked_pos = r02 == 1
    locked = locked_neg | locked_pos

    # Keep the unlocked branch finite at the locked entries so gradients stay clean, and clamp
    # float round-off past +-1 (e.g. 1.0000001 in float32) that would make asin NaN.
    safe_r02 = torch.where(locked, torch.zeros_like(r02), r02).clamp(-1.0, 1.0)
    e2 = -torch.asin(safe_r02)
    cos_e2 = torch.cos(e2)
    e1 = torch.atan2(rotmat[..., 1, 2] / cos_e2, rotmat[..., 2, 2] / cos_e2)
    e3 = torch.atan2(rotmat[..., 0, 1] / cos_e2, rotmat[..., 0, 0] / cos_e2)

    delta = torch.atan2(rotmat[..., 0, 1], rotmat[..., 0, 2])
    half_pi = torch.full_like(r02, math.pi / 2)
    e1 = torch.where(locked, delta, e1)
    e2 = torch.where(locked_neg, half_pi, torch.where(locked_pos, -half_pi, e2))
    e3 = torch.where(locked, torch.zeros_like(e3), e3)
    return torch.stack([e1, e2, e3], dim=-1)


def rotvec_to_euler_protocol(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3) exponential map -> (..., 3) protocol Euler angles (see rotmat_to_euler_protocol)."""
    return rotmat_to_euler_protocol(rotvec_to_rotmat(rotvec))


def quat_slerp(q0: torch.Tensor, q1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Spherical interpolation of XYZW unit quaternions (..., 4) at weights t (...), shortest path."""
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    t = t.unsqueeze(-1)
    omega = torch.acos(dot)
    sin_omega = torch.sin(omega)
    near = sin_omega < 1e-6
    safe = torch.where(near, torch.ones_like(sin_omega), sin_omega)
    w0 = torch.where(near, 1 - t, torch.sin((1 - t) * omega) / safe)
    w1 = torch.where(near, t, torch.sin(t * omega) / safe)
    q = w0 * q0 + w1 * q1
    return q / q.norm(dim=-1, keepdim=True)


def rotvec_slerp(r0: torch.Tensor, r1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Geodesic interpolation between axis-angle rotations (..., 3) at weights t (...)."""
    return quat_to_rotvec(quat_slerp(rotvec_to_quat(r0), rotvec_to_quat(r1), t))


def rotvec_nearest(rotvec: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """rotvec (..., 3), angle in [0, pi] -> the same rotation as the axis-angle nearer ``reference``
    (..., 3): itself or the turn the other way round (angle - 2 pi about the same axis), so an
    exp-map stored past pi and a rotation made from it stay in one chart (their values close)."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    other = rotvec - 2 * math.pi * rotvec / angle.clamp_min(1e-12)
    closer = (other - reference).norm(dim=-1) < (rotvec - reference).norm(dim=-1)
    return torch.where(closer[..., None], other, rotvec)
