"""Rest-pose alignment between a source rig and SMPL-24, computed once per source skeleton.

For every mapped SMPL joint k the alignment A[k] is the constant rotation with

    G_smpl[k](t) = G_source[map[k]](t) @ A[k]

so that at every frame SMPL's bones point where the source's do: A[k] takes SMPL's rest bone
direction (k -> its child) onto the source's rest bone direction (map[k] -> map[child]). The
swing is exact on the primary child bone; the twist about it is the one that best aligns the other
child bones (pelvis: the hips; spine3: the collars) or, for a single bone, the parent's, so a
twisted rest pose carries down the chain. Everything here is rest geometry: float64 numpy.
"""

from __future__ import annotations

import numpy as np

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS

__all__ = ["up_axis_matrix", "shortest_arc", "body_frame", "rest_alignment", "PRIMARY_CHILD"]

# The child whose bone fixes a joint's swing where SMPL has several: the spine, not a hip or collar.
PRIMARY_CHILD = {0: 3, 9: 12}
_MIN_BONE_M = 1e-3
_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}


def _children(k: int) -> list[int]:
    kids = [c for c, p in enumerate(SMPL_PARENTS) if p == k]
    primary = PRIMARY_CHILD.get(k)
    return sorted(kids, key=lambda c: c != primary)


def up_axis_matrix(up: str) -> np.ndarray:
    """(3, 3) rotation taking a rig world whose up axis is ``up`` (x, y, z, signed) to SMPL's (Y up)."""
    up = up.strip().lower()
    sign = -1.0 if up.startswith("-") else 1.0
    axis = np.zeros(3)
    axis["xyz".index(up.lstrip("+-"))] = sign
    return shortest_arc(axis, np.array([0.0, 1.0, 0.0]))


def shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3,) directions a, b -> (3, 3) the smallest rotation taking a onto b (any axis when opposite)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        helper = np.eye(3)[np.argmin(np.abs(a))]
        axis = np.cross(a, helper)
        return _axis_angle(axis / np.linalg.norm(axis), np.pi)
    return _axis_angle(axis / s, np.arctan2(s, c))


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def body_frame(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(3, 3) columns (left, up, forward) of a body: up exact, left made orthogonal; SMPL's is I."""
    y = up / np.linalg.norm(up)
    x = left - (left @ y) * y
    x = x / np.linalg.norm(x)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def _frame_of(rest: np.ndarray, idx: list[int | None]) -> np.ndarray:
    """Body frame from the hips (left - right) and pelvis -> highest mapped spine/neck joint."""
    pelvis, lhip, rhip = idx[_J["pelvis"]], idx[_J["left_hip"]], idx[_J["right_hip"]]
    tops = [idx[_J[n]] for n in ("neck", "spine3", "spine2", "spine1", "head") if idx[_J[n]] is not None]
    up = rest[tops[0]] - rest[pelvis] if tops else np.array([0.0, 1.0, 0.0])
    return body_frame(rest[lhip] - rest[rhip], up)


def _pairs(
    k: int, smpl_rest: np.ndarray, src_rest: np.ndarray, idx: list[int | None]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(SMPL rest vector, source rest vector) for each child bone of k, primary first.

    A child unmapped or at zero distance in either rig is replaced by its own primary mapped
    descendant, so a bone that a rig splits into several (or leaves out) still counts once."""
    out = []
    for child in _children(k):
        d: int | None = child
        while d is not None:
            if idx[d] is not None:
                a, b = smpl_rest[d] - smpl_rest[k], src_rest[idx[d]] - src_rest[idx[k]]
                if np.linalg.norm(a) > _MIN_BONE_M and np.linalg.norm(b) > _MIN_BONE_M:
                    out.append((a, b))
                    break
            kids = _children(d)
            d = kids[0] if kids else None
    return out


def rest_alignment(smpl_rest_m: np.ndarray, src_rest_m: np.ndarray, idx: list[int | None]) -> np.ndarray:
    """smpl_rest_m: (24, 3) SMPL rest joints; src_rest_m: (J, 3) source rest joints in SMPL axes;
    idx: (24,) source index per SMPL joint or None. Returns A: (24, 3, 3), A[k] for unmapped joints
    equal to their parent's (they keep their rest orientation relative to it)."""
    frame = _frame_of(src_rest_m, idx) @ _frame_of(smpl_rest_m, list(range(24))).T
    align = np.zeros((24, 3, 3))
    for k, parent in enumerate(SMPL_PARENTS):
        base = frame if parent < 0 else align[parent]
        pairs = _pairs(k, smpl_rest_m, src_rest_m, idx) if idx[k] is not None else []
        if not pairs:
            align[k] = base
            continue
        a0, b0 = pairs[0]
        swing = shortest_arc(base @ a0, b0) @ base
        axis = b0 / np.linalg.norm(b0)
        num = den = 0.0
        for a, b in pairs[1:]:
            u, v = swing @ (a / np.linalg.norm(a)), b / np.linalg.norm(b)
            u, v = u - (u @ axis) * axis, v - (v @ axis) * axis
            num += axis @ np.cross(u, v)
            den += u @ v
        align[k] = (_axis_angle(axis, np.arctan2(num, den)) if len(pairs) > 1 else np.eye(3)) @ swing
    return align
