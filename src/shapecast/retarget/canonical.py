"""Canonical SMPL-24 rotations from a rig's motion: decided by the body's geometry, not the rig's.

Two rigs that capture the same body must give the same SMPL pose, so nothing here depends on how a
rig rolls its bones or on the pose its zero rotations stand in. Every SMPL joint's global rotation
maps its rest frame in SMPL's convention (T-pose, identity rest frames, SMPL's rest joints) to a
frame measured on the source body:

- trunk (pelvis, chest, head): the source segment's rotation times a constant turn per segment,
  ``G_smpl = G_src @ B``, which takes the segment's frame onto SMPL's: derived from the clip's
  standing frames (``retarget.reference``) for a rig, the identity for SMPL's own skeleton; the
  chest's rotation relative to the pelvis is spread evenly over spine1-3 and the head's relative to
  the chest over neck and head, so a neutral stance has zero spine rotations;
- collars: the shortest turn, in the chest's frame, of SMPL's collar bone onto the source's;
- upper and lower limbs: the bone direction between the source's joint positions, with the twist
  set by the knee's / elbow's hinge axis. The hinge axis is fixed in the thigh / upper arm, so it
  is measured once per clip where the joint bends (``hinge_axis``) and carried by the source's
  thigh / upper-arm rotation through the frames where the limb is straight;
- foot: the ankle -> toe direction, twisted so the shin stays in the foot's sagittal plane; the
  wrist turns the forearm onto the wrist -> hand direction with no twist (hand roll is not
  measurable from joint positions); the leaf joints (toes, hands) keep their rest rotation.

All functions are pure tensor code: ``(..., 3, 3)`` rotations act on column vectors.
"""

from __future__ import annotations

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS
from shapecast.geometry.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from shapecast.retarget.align import body_frame

__all__ = [
    "frame_rotation",
    "shortest_arc_batch",
    "hinge_axis",
    "body_alignment",
    "canonical_globals",
    "HINGE_REST_AXES",
    "LIMBS",
    "TRUNK_JOINTS",
]

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
_EPS = 1e-9
_MIN_BONE_M = 1e-3
# A hinge is measured on frames bent by more than this (above the kinks of SMPL's straight limbs,
# ``hinge_axis``); fewer than HINGE_MIN_WEIGHT frames' worth of sin^2(bend) and the fallback is used.
HINGE_MIN_BEND_DEG = 25.0
HINGE_MIN_WEIGHT = 2.0

# The rest hinge axis of each limb in SMPL's T-pose (a bent knee swings the shin backwards: +x; a bent
# elbow swings the forearm forwards, palms down: -y on the left arm, +y on the right).
HINGE_REST_AXES = {
    "left_hip": (1.0, 0.0, 0.0),
    "right_hip": (1.0, 0.0, 0.0),
    "left_shoulder": (0.0, -1.0, 0.0),
    "right_shoulder": (0.0, 1.0, 0.0),
}
# Joints whose rotation is the rig segment's own turn from its upright rest (``G_smpl = G_src @ B``).
TRUNK_JOINTS = frozenset(_J[n] for n in ("pelvis", "spine1", "spine2", "spine3", "neck", "head"))
# (upper joint, middle joint, end joint, distal joint): thigh/shin/foot and upper arm/forearm/hand.
LIMBS = tuple(
    tuple(_J[f"{side}_{j}"] for j in joints)
    for side in ("left", "right")
    for joints in (("hip", "knee", "ankle", "foot"), ("shoulder", "elbow", "wrist", "hand"))
)


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def _frame(primary: torch.Tensor, secondary: torch.Tensor) -> torch.Tensor:
    """(..., 3) directions -> (..., 3, 3) orthonormal columns (primary, secondary made orthogonal, their cross)."""
    x = _unit(primary)
    y = _unit(secondary - (secondary * x).sum(-1, keepdim=True) * x)
    return torch.stack([x, y, torch.linalg.cross(x, y)], dim=-1)


def frame_rotation(d0: torch.Tensor, s0: torch.Tensor, d: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """The rotation taking rest direction d0 exactly onto d, with the rest secondary direction s0
    turned as close as it can be onto s. (..., 3) each -> (..., 3, 3)."""
    return _frame(d, s) @ _frame(d0, s0).transpose(-1, -2)


def shortest_arc_batch(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3), (..., 3) -> (..., 3, 3) the smallest rotation taking direction a onto b (a, b not
    opposite: a body's bones never turn by 180 deg away from their rest direction in one step here)."""
    a, b = _unit(a), _unit(b)
    v = torch.linalg.cross(a, b)
    c = (a * b).sum(-1)[..., None, None]
    k = torch.zeros(*v.shape[:-1], 3, 3, dtype=v.dtype, device=v.device)
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k = k - k.transpose(-1, -2)
    eye = torch.eye(3, dtype=v.dtype, device=v.device)
    return eye + k + (k @ k) / (1 + c).clamp_min(1e-6)


def _fraction(rot: torch.Tensor, f: float) -> torch.Tensor:
    """(..., 3, 3) -> the same rotation about the same axis by ``f`` times its angle."""
    return rotvec_to_rotmat(f * rotmat_to_rotvec(rot))


def hinge_axis(upper_g: torch.Tensor, upper: torch.Tensor, lower: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """The hinge axis of a knee or elbow, fixed in the upper segment's frame, from the frames where
    the joint bends: upper_g (..., T, 3, 3) the source's upper-segment rotations; upper, lower
    (..., T, 3) the two bone vectors; fallback (3,) the axis to use where the clip bends the joint
    too little to tell. Returns (..., 3) the axis in the upper segment's frame.

    The evidence is positional (the two bones' cross product), so a canonical motion measured again
    through SMPL's skeleton gives the same axis: re-canonicalising is exact. Bends under
    ``HINGE_MIN_BEND_DEG`` are not evidence: SMPL's mean body stands with its left knee kinked by
    15 degrees and its left elbow by 23, which would otherwise read as a bend about the kink's axis
    and turn a straight limb's thigh or upper arm by up to 80 degrees."""
    n = torch.linalg.cross(_unit(upper), _unit(lower))
    sin = n.norm(dim=-1)
    bent = sin > np.sin(np.deg2rad(HINGE_MIN_BEND_DEG))
    w = torch.where(bent, sin**2, torch.zeros_like(sin))
    local = (upper_g.transpose(-1, -2) @ _unit(n)[..., None])[..., 0]
    measured = _unit((w[..., None] * local).sum(-2))
    enough = (w.sum(-1) >= HINGE_MIN_WEIGHT)[..., None]
    return torch.where(enough, measured, fallback.to(measured).expand_as(measured))


def body_alignment(src_rest_m: np.ndarray, smpl_rest_m: np.ndarray, idx: list[int | None]) -> np.ndarray:
    """(3, 3) the turn about the vertical taking SMPL's rest facing onto the rig's, for a rig whose
    rest pose stands upright (y up): its trunk segments map to SMPL by ``G_smpl = G_src @ B``."""
    lh, rh = _J["left_hip"], _J["right_hip"]
    up = np.array([0.0, 1.0, 0.0])
    src = body_frame(src_rest_m[idx[lh]] - src_rest_m[idx[rh]], up)
    smpl = body_frame(smpl_rest_m[lh] - smpl_rest_m[rh], up)
    return src @ smpl.T


def _top(idx: list[int | None], names: tuple[str, ...]) -> int | None:
    return next((idx[_J[n]] for n in names if idx[_J[n]] is not None), None)


class _Source:
    """A source motion as the steps of ``canonical_globals`` read it (shapes there): ``g`` global
    rotations, ``p`` joints, ``idx`` the source joint per SMPL joint, ``ref_m`` one pose (numpy)."""

    def __init__(
        self, g: torch.Tensor, p: torch.Tensor, idx: list[int | None], smpl_rest_m: torch.Tensor, ref_m: np.ndarray
    ):
        self.g, self.p, self.idx, self.smpl_rest_m, self.ref_m = g, p, idx, smpl_rest_m, ref_m
        self.lead = g.shape[:-3]

    def pos(self, k: int | list[int]) -> torch.Tensor:
        """(..., 3) the source position of SMPL joint k, or (..., K, 3) of a list of joints."""
        return self.p[..., [self.idx[j] for j in k] if isinstance(k, list) else self.idx[k], :]

    def rest(self, k: int | list[int], c: int | list[int]) -> torch.Tensor:
        """SMPL's rest bone k -> c, (..., 3) or (..., K, 3) for lists, broadcast over the frames."""
        bone = self.smpl_rest_m[c] - self.smpl_rest_m[k]
        return bone.expand(*self.lead, *bone.shape)

    def bone_m(self, k: int, c: int) -> float:
        """The length of the source's bone between SMPL joints k and c in its one pose."""
        return float(np.linalg.norm(self.ref_m[self.idx[c]] - self.ref_m[self.idx[k]]))


def canonical_globals(
    src_g: torch.Tensor,
    src_p: torch.Tensor,
    idx: list[int | None],
    smpl_rest_m: torch.Tensor,
    src_ref_m: np.ndarray,
    trunk_align: torch.Tensor,
    hinge_fallback: dict[int, torch.Tensor],
) -> torch.Tensor:
    """SMPL-24 global rotations (..., T, 24, 3, 3) of a source motion (leading dims: clips).

    src_g: (..., T, J, 3, 3) source global rotations, src_p: (..., T, J, 3) source joints, both in SMPL axes;
    idx: (24,) source joint per SMPL joint (None: unmapped); smpl_rest_m: (24, 3) SMPL rest joints;
    src_ref_m: (J, 3) numpy, the source's joints in SMPL axes in one pose (read only to tell which
    bones have a length, in numpy so that tracing for ONNX sees no data-dependent branch);
    trunk_align: (3, 3) one turn ``B`` for every trunk segment, or (3, 3, 3) those of the pelvis,
    chest and head; hinge_fallback: {upper SMPL joint: (3,) hinge axis in the source segment's frame}
    used when a clip does not bend that limb enough to measure it.
    """
    src = _Source(src_g, src_p, idx, smpl_rest_m, src_ref_m)
    out: list[torch.Tensor | None] = [None] * 24
    _trunk(out, src, trunk_align if trunk_align.ndim == 3 else trunk_align.expand(3, 3, 3))
    _collars(out, src)
    _limbs(out, src, hinge_fallback)
    return torch.stack(out, dim=-3)


def _trunk(out: list, src: _Source, trunk: torch.Tensor) -> None:
    """Pelvis, chest and head from their segments (``trunk``: (3, 3, 3) their turns), the turns
    between them shared evenly: into ``out``."""
    idx = src.idx
    eye = torch.eye(3, dtype=src.g.dtype, device=src.g.device).expand(*src.lead, 3, 3)

    def seg(j: int, s: int) -> torch.Tensor:
        return src.g[..., j, :, :] @ trunk[s]

    out[0] = seg(idx[0], 0)
    chest = _top(idx, ("spine3", "spine2", "spine1"))
    step = _fraction(out[0].transpose(-1, -2) @ seg(chest, 1), 1 / 3) if chest is not None else eye
    for name in ("spine1", "spine2", "spine3"):
        out[_J[name]] = out[SMPL_PARENTS[_J[name]]] @ step
    head = _top(idx, ("head", "neck"))
    step = _fraction(out[_J["spine3"]].transpose(-1, -2) @ seg(head, 2), 1 / 2) if head is not None else eye
    out[_J["neck"]] = out[_J["spine3"]] @ step
    out[_J["head"]] = out[_J["neck"]] @ step


def _collars(out: list, src: _Source) -> None:
    """Turn SMPL's collar bone onto the source's collar -> shoulder direction, in the chest's frame.
    The sides (and in ``_limbs`` the limbs) that exist are computed together: on 50 frames the cost
    is per op, not per element."""
    idx = src.idx
    collars = [_J[f"{side}_collar"] for side in ("left", "right")]
    for k in collars:
        out[k] = out[SMPL_PARENTS[k]]  # unmapped or bone-less: no turn
    mapped = [
        (k, _J[n])
        for k, n in zip(collars, ("left_shoulder", "right_shoulder"))
        if idx[k] is not None and idx[_J[n]] is not None and src.bone_m(k, _J[n]) > _MIN_BONE_M
    ]
    if mapped:
        ks, shs = [k for k, _ in mapped], [sh for _, sh in mapped]
        chest_g = torch.stack([out[SMPL_PARENTS[k]] for k in ks], dim=-3)  # (..., C, 3, 3)
        now = (chest_g.transpose(-1, -2) @ (src.pos(shs) - src.pos(ks))[..., None])[..., 0]
        turned = chest_g @ shortest_arc_batch(src.rest(ks, shs), now)
        for i, k in enumerate(ks):
            out[k] = turned[..., i, :, :]


def _limbs(out: list, src: _Source, hinge_fallback: dict[int, torch.Tensor]) -> None:
    """Limbs: bone directions from positions, twist from the hinge (``hinge_axis``); into ``out``."""
    idx = src.idx
    whole = [limb for limb in LIMBS if all(idx[j] is not None for j in limb[:3])]
    for limb in LIMBS:
        if limb not in whole:  # an unmapped limb keeps its rest pose
            for j in limb:
                out[j] = out[SMPL_PARENTS[j]]
    if not whole:
        return
    upper, middle, end, distal = (list(c) for c in zip(*whole))
    a, b = src.pos(middle) - src.pos(upper), src.pos(end) - src.pos(middle)  # (..., L, 3)
    upper_g = src.g[..., [idx[j] for j in upper], :, :]  # (..., L, 3, 3)
    # hinge_axis sums over the frames: the limb axis goes in front of the frame axis there.
    fallback = torch.stack([hinge_fallback[j].to(src.g) for j in upper])
    axis_local = hinge_axis(
        upper_g.movedim(-3, -4), a.movedim(-2, -3), b.movedim(-2, -3), fallback
    )  # (..., L, 3) over clips
    n = (upper_g @ axis_local.unsqueeze(-3)[..., None])[..., 0]
    n0 = torch.as_tensor(
        [HINGE_REST_AXES[SMPL_JOINT_NAMES[j]] for j in upper], dtype=src.g.dtype, device=src.g.device
    ).expand(*src.lead, -1, 3)
    upper_r, mid_g = frame_rotation(src.rest(upper, middle), n0, a, n), frame_rotation(src.rest(middle, end), n0, b, n)
    end_r = _limb_ends(src, middle, end, distal, mid_g)
    for i, limb in enumerate(whole):
        out[limb[0]], out[limb[1]] = upper_r[..., i, :, :], mid_g[..., i, :, :]
        out[limb[2]] = out[limb[3]] = end_r[i]


def _limb_ends(
    src: _Source, middle: list[int], end: list[int], distal: list[int], mid_g: torch.Tensor
) -> list[torch.Tensor]:
    """The end joints' rotations (ankle, wrist) of the limbs ``middle`` -> ``end`` -> ``distal``,
    mid_g: (..., L, 3, 3) their middle joints' -> L of (..., 3, 3)."""
    end_r = list(mid_g.unbind(-3))  # a missing hand / foot bone: the end joint follows the middle one
    has_distal = [
        i for i, (e, d) in enumerate(zip(end, distal)) if src.idx[d] is not None and src.bone_m(e, d) >= _MIN_BONE_M
    ]
    feet = [i for i in has_distal if distal[i] in (_J["left_foot"], _J["right_foot"])]
    hands = [i for i in has_distal if i not in feet]
    if feet:  # the shin stays in the foot's sagittal plane
        e, d, m = ([c[i] for i in feet] for c in (end, distal, middle))
        for i, r in zip(
            feet,
            frame_rotation(src.rest(e, d), src.rest(e, m), src.pos(d) - src.pos(e), src.pos(m) - src.pos(e)).unbind(-3),
        ):
            end_r[i] = r
    if hands:
        e, d = [end[i] for i in hands], [distal[i] for i in hands]
        g = mid_g[..., hands, :, :]
        for i, r in zip(
            hands, (shortest_arc_batch((g @ src.rest(e, d)[..., None])[..., 0], src.pos(d) - src.pos(e)) @ g).unbind(-3)
        ):
            end_r[i] = r
    return end_r
