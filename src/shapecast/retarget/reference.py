"""The reference a conversion needs, derived from the motion rather than from the rig's rest pose.

A rig's zero rotations need not be a standing body: production exports put every rest offset
along the joint's local +x with the orientation in the channels, or stand in an A-pose, or give
each joint an arbitrary orient. What retargeting needs from a rest pose is three constant turns
per trunk segment (pelvis, chest, head: ``G_smpl = G_source @ B``) and, for a limb that a clip
never bends, its hinge axis. Both come from the clip's **standing frames** instead:

- standing: both knees within 20 degrees of straight, the trunk (hip centre -> shoulders) within 20
  degrees of vertical, the shoulders' line within 20 degrees of the hips' (no twist) and the head
  (neck -> head) within 30 degrees of the trunk's line, all from joint positions; the reference is the 5 % of
  frames nearest to that (at least one), ``Reference.standing`` says whether they all meet it;
- on those frames each trunk segment is taken to stand upright, facing where the joint positions
  say: left along the hips' line (pelvis) or the shoulders' (chest), as SMPL's rest joints define
  the same lines, and the head turned as the chest. Only these left-right lines are read: rigs place
  their chest, neck, head and even shoulder joints at other heights (CMU's BVH conversion puts the
  arms 12 cm above its ASF's), which tilts any line up the trunk by degrees, but not the lines
  across it. ``B`` is the rotation mean of ``G_source(t)^T U(t)`` over the frames;
- a hinge fallback: SMPL's rest hinge axis carried by the shortest turn of SMPL's rest bone onto
  the source's upper limb on those frames, in the source segment's frame.

Everything is a function of the source's global rotations and joint positions, so two rigs that
carry the same take (whatever their rest poses, joint orients or bone rolls) get the same SMPL pose:
a constant change of a segment's frame, ``G' = G Q``, gives ``B' = Q^T B`` and ``G' B' = G B``.
``rest_reference`` is the alternative for a rig whose rest pose is known to be the standing body.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES
from shapecast.retarget.align import rest_alignment, shortest_arc
from shapecast.retarget.canonical import body_alignment

__all__ = [
    "Reference",
    "motion_reference",
    "rest_reference",
    "standing_scores",
    "STANDING_LIMITS_DEG",
    "TRUNK_TOP",
    "trunk_line",
    "TRUNK_SEGMENTS",
    "trunk_source_joints",
]

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
STANDING_LIMITS_DEG = {"knee": 20.0, "trunk": 20.0, "twist": 20.0, "head": 30.0}
NEAREST_FRACTION = 0.05
# The SMPL joints whose source segment's rotation carries each trunk segment (the first mapped).
TRUNK_SEGMENTS = {"pelvis": ("pelvis",), "chest": ("spine3", "spine2", "spine1"), "head": ("head", "neck")}
# The top of the trunk's line: the shoulders' midpoint (where every rig puts the same joints, the
# upper arms'), else the first mapped of these. Rigs place their chest, neck and head joints anywhere.
TRUNK_TOP = ("spine3", "spine2", "spine1", "neck", "head")
_LEGS = (("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle"))
_UPPER = {
    "left_hip": "left_knee",
    "right_hip": "right_knee",
    "left_shoulder": "left_elbow",
    "right_shoulder": "right_elbow",
}


@dataclass(frozen=True, eq=False)
class Reference:
    """What one conversion derived from its motion (or, ``kind == "rest"``, from the rig's rest pose).

    trunk_align: (3, 3, 3) ``B`` of the pelvis, chest and head segments; hinge_fallback: {upper SMPL
    joint: (3,) hinge axis in the source segment's frame}; frames: the reference frames (indices);
    standing: whether they meet ``STANDING_LIMITS_DEG``; src_ref_m: (J, 3) the source joints (SMPL
    axes) at the middle reference frame, which tell which bones have a length."""

    kind: str
    trunk_align: np.ndarray
    hinge_fallback: dict[int, np.ndarray]
    src_ref_m: np.ndarray
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    standing: bool = True
    num_frames: int = 0

    @property
    def middle_frame(self) -> int:
        return int(self.frames[len(self.frames) // 2]) if len(self.frames) else 0

    def describe(self) -> str:
        if self.kind == "rest":
            return "reference: the rig's rest pose"
        what = "standing frames" if self.standing else "frames nearest to standing (not all stand)"
        return f"reference: {len(self.frames)} {what} of {self.num_frames} (frame {self.middle_frame} in the middle)"


def trunk_source_joints(idx: list[int | None]) -> dict[str, int | None]:
    """The source joint whose rotation carries each trunk segment (None: unmapped)."""
    return {
        seg: next((idx[_J[n]] for n in names if idx[_J[n]] is not None), None) for seg, names in TRUNK_SEGMENTS.items()
    }


def _deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3), (..., 3) -> (...) angle between the vectors, degrees."""
    return torch.rad2deg(torch.atan2(torch.linalg.cross(a, b).norm(dim=-1), (a * b).sum(-1)))


def _first(idx: list[int | None], names: tuple[str, ...]) -> str | None:
    return next((n for n in names if idx[_J[n]] is not None), None)


def _pair(idx: list[int | None], a: str, b: str) -> tuple[str, str] | None:
    return (a, b) if idx[_J[a]] is not None and idx[_J[b]] is not None else None


def trunk_line(p: torch.Tensor, idx: list[int | None]) -> torch.Tensor:
    """(..., J, 3) joints (SMPL's: ``idx`` the identity) -> (..., 3) the trunk's line: hip centre ->
    shoulders' midpoint (else -> the first mapped of ``TRUNK_TOP``)."""
    hips = 0.5 * (p[..., idx[_J["left_hip"]], :] + p[..., idx[_J["right_hip"]], :])
    if _pair(idx, "left_shoulder", "right_shoulder"):
        return 0.5 * (p[..., idx[_J["left_shoulder"]], :] + p[..., idx[_J["right_shoulder"]], :]) - hips
    return p[..., idx[_J[_first(idx, TRUNK_TOP)]], :] - hips


def _lines(idx: list[int | None]) -> dict[str, tuple[str, str] | None]:
    """The SMPL joints whose positions give each direction beside the trunk's: the shoulders' left
    line (else the collars'), the head's line (neck -> head)."""
    return {
        "shoulders": _pair(idx, "left_shoulder", "right_shoulder") or _pair(idx, "left_collar", "right_collar"),
        "head": _pair(idx, "neck", "head"),
    }


def _vectors(p: torch.Tensor, idx: list[int | None], lines: dict) -> dict[str, torch.Tensor]:
    """(..., J, 3) source joints (or SMPL's, with ``idx`` the identity) -> (..., 3) direction vectors."""

    def at(name: str) -> torch.Tensor:
        return p[..., idx[_J[name]], :]

    out = {"hips": at("left_hip") - at("right_hip"), "trunk": trunk_line(p, idx)}
    out["shoulders"] = at(lines["shoulders"][0]) - at(lines["shoulders"][1]) if lines["shoulders"] else out["hips"]
    out["head"] = at(lines["head"][1]) - at(lines["head"][0]) if lines["head"] else out["trunk"]
    return out


def standing_scores(src_p: torch.Tensor, idx: list[int | None]) -> torch.Tensor:
    """(T, J, 3) source joints in SMPL axes (Y up) -> (T,) how far each frame is from standing:
    the largest of its figures over their limits (``STANDING_LIMITS_DEG``); <= 1 is standing."""
    lines = _lines(idx)
    v = _vectors(src_p, idx, lines)
    up = torch.tensor([0.0, 1.0, 0.0], dtype=src_p.dtype, device=src_p.device)
    knees = torch.stack(
        [
            _deg(src_p[:, idx[_J[k]]] - src_p[:, idx[_J[h]]], src_p[:, idx[_J[a]]] - src_p[:, idx[_J[k]]])
            for h, k, a in _LEGS
        ],
        dim=-1,
    ).amax(-1)
    flat = torch.tensor([1.0, 0.0, 1.0], dtype=src_p.dtype, device=src_p.device)
    figures = {
        "knee": knees,
        "trunk": _deg(v["trunk"], up.expand_as(v["trunk"])),
        "twist": _deg(v["hips"] * flat, v["shoulders"] * flat),
        "head": _deg(v["head"], v["trunk"]) if lines["head"] else torch.zeros_like(knees),
    }
    return torch.stack([figures[k] / lim for k, lim in STANDING_LIMITS_DEG.items()], dim=-1).amax(-1)


def _rotation_mean(m: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations -> the rotation nearest their sum (chordal mean)."""
    u, _, vt = np.linalg.svd(m.sum(0))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _body_frames(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(..., 3) left and up directions -> (..., 3, 3) columns (left, up, forward): up exact, left made
    orthogonal (``align.body_frame`` for many at once)."""
    y = up / np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-12)
    x = left - (left * y).sum(-1, keepdims=True) * y
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def _frames(p: torch.Tensor, idx: list[int | None], smpl_rest_m: np.ndarray) -> dict[str, np.ndarray]:
    """(T, 3, 3) the pelvis, chest and head frames U(t) of the module docstring (SMPL world) for
    source joints ``p`` (T, J, 3) in SMPL axes."""
    lines = _lines(idx)
    src = {k: v.numpy() for k, v in _vectors(p, idx, lines).items()}
    smpl = {k: v.numpy() for k, v in _vectors(torch.as_tensor(smpl_rest_m)[None], list(range(24)), lines).items()}
    up = np.array([0.0, 1.0, 0.0])

    def frame(left: str) -> np.ndarray:
        return _body_frames(src[left], np.broadcast_to(up, src[left].shape)) @ _body_frames(smpl[left][0], up).T

    chest = frame("shoulders")
    return {"pelvis": frame("hips"), "chest": chest, "head": chest}


def _shortest_arcs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 3), (N, 3) -> (N, 3, 3) the smallest rotations taking each a onto b."""
    return np.stack([shortest_arc(x, y) for x, y in zip(a, b)])


def motion_reference(
    src_g: torch.Tensor,
    src_p: torch.Tensor,
    idx: list[int | None],
    smpl_rest_m: np.ndarray,
    hinge_rest_axes: dict[str, tuple],
) -> Reference:
    """The reference of one motion (module docstring). src_g: (T, J, 3, 3) source global rotations,
    src_p: (T, J, 3) joints, both in SMPL axes; idx: (24,) source joint per SMPL joint;
    smpl_rest_m: (24, 3); hinge_rest_axes: {upper SMPL joint name: SMPL's rest hinge axis}."""
    score = standing_scores(src_p, idx)
    standing = torch.nonzero(score <= torch.quantile(score, NEAREST_FRACTION)).flatten()
    is_standing = bool(score[standing].max() <= 1)
    frames = standing.cpu().numpy()
    g = src_g[standing].double().cpu().numpy()
    u = _frames(src_p[standing].double().cpu(), idx, smpl_rest_m)
    seg = trunk_source_joints(idx)
    align = np.stack(
        [
            _rotation_mean(np.swapaxes(g[:, seg[s]], -1, -2) @ u[s]) if seg[s] is not None else np.eye(3)
            for s in TRUNK_SEGMENTS
        ]
    )

    p = src_p[standing].double().cpu().numpy()
    fallback = {}
    for name, axis in hinge_rest_axes.items():
        k, child = _J[name], _J[_UPPER[name]]
        if idx[k] is None or idx[child] is None:
            continue
        parent = u["pelvis"] if name.endswith("hip") else u["chest"]  # the segment SMPL's limb hangs from at rest
        bone_rest = smpl_rest_m[child] - smpl_rest_m[k]
        bone = p[:, idx[child]] - p[:, idx[k]]
        swing = _shortest_arcs(parent @ bone_rest, bone) @ parent
        world = swing @ np.asarray(axis)
        local = (np.swapaxes(g[:, idx[k]], -1, -2) @ world[..., None])[..., 0].sum(0)
        fallback[k] = local / max(float(np.linalg.norm(local)), 1e-12)
    src_ref = src_p[int(frames[len(frames) // 2])].double().cpu().numpy()
    return Reference("motion", align, fallback, src_ref, frames, is_standing, int(src_p.shape[0]))


def rest_reference(
    src_rest_m: np.ndarray, smpl_rest_m: np.ndarray, idx: list[int | None], hinge_rest_axes: dict[str, tuple]
) -> Reference:
    """The reference of a rig whose rest pose is the standing body facing forward (SMPL's own, or a
    rig known to be such): every trunk segment turns as ``body_alignment``, hinges fall back to the
    rest alignment of SMPL's rest axes. src_rest_m: (J, 3) the rig's rest joints in SMPL axes."""
    align = rest_alignment(smpl_rest_m, src_rest_m, idx)
    fallback = {_J[n]: align[_J[n]] @ np.asarray(a) for n, a in hinge_rest_axes.items()}
    trunk = np.repeat(body_alignment(src_rest_m, smpl_rest_m, idx)[None], 3, axis=0)
    return Reference("rest", trunk, fallback, src_rest_m)
