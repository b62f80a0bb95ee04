"""Retargeting of any rig with per-frame joint rotations to canonical SMPL-24.

The SMPL pose depends only on the captured body, not on the rig it came through nor on the pose
its zero rotations stand in (``retarget.canonical``): trunk rotations from the rig's segments,
turned onto SMPL's by constants derived from the clip's standing frames (``retarget.reference``)
and spread evenly along SMPL's spine; limb directions from the source's joint positions, their
twist from the knee's and elbow's hinge axes. Limbs point exactly where the source's do.

The root follows the source's hip centre, scaled by SMPL leg length / source leg length so that
planted feet stay planted on the smaller or larger body; a constant vertical offset then puts
SMPL's soles on the floor (y = 0) where the source's feet are planted, and a smooth per-frame lift
(reported) keeps them out of the floor where the mocap feet dip below it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS, smpl_skeleton
from shapecast.data.motion import Motion, RigMotion
from shapecast.errors import InputError
from shapecast.geometry.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.align import up_axis_matrix
from shapecast.retarget.canonical import HINGE_REST_AXES, TRUNK_JOINTS, canonical_globals
from shapecast.retarget.contact import FOOT_JOINTS, ground_lift_m, lowest_sole_m, planted_mask
from shapecast.retarget.joint_map import JointMap, builtin_map, detect_map
from shapecast.retarget.reference import Reference, motion_reference, rest_reference

__all__ = [
    "Retargeter",
    "Retargeted",
    "retarget",
    "canonical_smpl_poses",
    "globals_to_locals",
    "locals_to_globals",
    "chain_length_m",
]

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
GROUND_QUANTILE = 0.05
_LEGS = (("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle"))


def globals_to_locals(globals_: torch.Tensor, parents: tuple[int, ...]) -> torch.Tensor:
    """(..., J, 3, 3) global rotations -> local rotations L[i] = G[parent]^T G[i] (root: G[0])."""
    par = [p if p >= 0 else i for i, p in enumerate(parents)]
    parent_g = globals_[..., par, :, :]
    local = parent_g.transpose(-1, -2) @ globals_
    root = [i for i, p in enumerate(parents) if p < 0]
    local[..., root, :, :] = globals_[..., root, :, :]
    return local


def locals_to_globals(locals_: torch.Tensor, parents: tuple[int, ...]) -> torch.Tensor:
    """(..., J, 3, 3) local rotations -> global rotations."""
    out: list[torch.Tensor] = []
    for i, p in enumerate(parents):
        out.append(locals_[..., i, :, :] if p < 0 else out[p] @ locals_[..., i, :, :])
    return torch.stack(out, dim=-3)


def chain_length_m(skeleton: Skeleton, a: int, b: int) -> float:
    """Bone lengths summed along the tree from joint ``a`` to joint ``b`` (the same in every pose)."""

    def up(j: int) -> list[int]:
        out = [j]
        while skeleton.parents[out[-1]] >= 0:
            out.append(skeleton.parents[out[-1]])
        return out

    above_a, above_b = up(a), up(b)
    common = next(j for j in above_a if j in above_b)
    bones = above_a[: above_a.index(common)] + above_b[: above_b.index(common)]
    return float(sum(np.linalg.norm(skeleton.offsets_m[j]) for j in bones))


def _leg_length_m(skeleton: Skeleton, idx: list[int]) -> float:
    return float(
        np.mean([sum(chain_length_m(skeleton, idx[_J[a]], idx[_J[b]]) for a, b in zip(leg, leg[1:])) for leg in _LEGS])
    )


@dataclass(frozen=True, eq=False)
class Retargeted:
    """The converted motion and what the conversion used (the quality report reads it)."""

    motion: Motion
    retargeter: Retargeter
    ground_offset_m: float
    lift_m: torch.Tensor | None = None
    """(T,) the smooth upward shift that kept the soles out of the floor (None: not applied)."""
    reference: Reference | None = None
    """The trunk turns and hinge fallbacks the conversion used, and the frames they came from."""


REFERENCES = ("motion", "rest")


class Retargeter:
    """Everything fixed per (source skeleton, joint map, SMPL shape): index map, axis change and
    leg-length scale. ``__call__`` converts motions of that skeleton; ``reference``: "motion" (the
    trunk turns and hinge fallbacks from each clip's standing frames, whatever the rig's rest pose)
    or "rest" (from the rig's rest pose, for a rig known to stand upright in it); None: the joint
    map's, else "motion"."""

    def __init__(
        self,
        skeleton: Skeleton,
        joint_map: JointMap,
        up_axis: str = "y",
        betas=None,
        source: str | None = None,
        reference: str | None = None,
    ):
        reference = reference or joint_map.reference or "motion"
        if reference not in REFERENCES:
            raise InputError(f"reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
        self.reference_kind = reference
        self.source_skeleton = skeleton
        self.joint_map = joint_map
        self.up_axis = joint_map.up or up_axis
        self.betas = np.zeros(10, np.float32) if betas is None else np.asarray(betas, np.float32).reshape(10)
        self.smpl_skeleton = smpl_skeleton(self.betas)
        self.idx = joint_map.indices(skeleton)
        self.rig_to_smpl = up_axis_matrix(self.up_axis)  # (3, 3) rig world -> SMPL world
        self.src_rest_m = skeleton.rest_positions_m() @ self.rig_to_smpl.T
        self.smpl_rest_m = self.smpl_skeleton.rest_positions_m()
        self._check_source_ancestry(source)
        src_leg = _leg_length_m(skeleton, self.idx)
        if src_leg < 1e-3:
            raise InputError(
                "the mapped hip, knee and ankle joints of the source coincide: cannot scale the legs", source
            )
        self.scale = _leg_length_m(self.smpl_skeleton, list(range(24))) / src_leg
        hips = [_J["left_hip"], _J["right_hip"]]
        self.smpl_hip_centre_rel_m = self.smpl_rest_m[hips].mean(0) - self.smpl_rest_m[0]

    def _check_source_ancestry(self, source: str | None) -> None:
        """A mapped SMPL joint's source joint must descend from its mapped SMPL ancestor's."""
        parents = self.source_skeleton.parents
        for k, parent in enumerate(SMPL_PARENTS):
            anc = parent
            while anc >= 0 and self.idx[anc] is None:
                anc = SMPL_PARENTS[anc]
            if self.idx[k] is None or anc < 0:
                continue
            j, target = self.idx[k], self.idx[anc]
            while j >= 0 and j != target:
                j = parents[j]
            if j != target:
                names = self.source_skeleton.joint_names
                raise InputError(
                    f"joint map {self.joint_map.name!r}: {SMPL_JOINT_NAMES[k]} -> {names[self.idx[k]]!r} is not below "
                    f"{SMPL_JOINT_NAMES[anc]} -> {names[self.idx[anc]]!r} in the source hierarchy",
                    self.joint_map.path or source,
                )

    def source_fk(self, rig: RigMotion) -> tuple[torch.Tensor, torch.Tensor]:
        """Source global rotations (T, J, 3, 3) and joint positions (T, J, 3), in SMPL axes, metres."""
        globals_, pos = rig.forward()
        m = torch.as_tensor(self.rig_to_smpl, dtype=globals_.dtype, device=globals_.device)
        return m @ globals_ @ m.T, pos @ m.T

    @cached_property
    def rest_reference(self) -> Reference:
        """The reference read off the rig's rest pose (``reference.rest_reference``)."""
        return rest_reference(self.src_rest_m, self.smpl_rest_m, self.idx, HINGE_REST_AXES)

    def reference_of(self, src_g: torch.Tensor, src_p: torch.Tensor) -> Reference:
        """The reference of one motion: (T, J, 3, 3) source global rotations, (T, J, 3) joints, SMPL axes."""
        if self.reference_kind == "rest":
            return self.rest_reference
        return motion_reference(src_g, src_p, self.idx, self.smpl_rest_m, HINGE_REST_AXES)

    def __call__(self, rig: RigMotion, fit_ground: bool = True, reference: Reference | None = None) -> Retargeted:
        """Convert ``rig`` (of this retargeter's skeleton); ``reference``: use this one (e.g. another
        clip's) instead of the motion's own."""
        same = rig.skeleton is self.source_skeleton or (
            rig.skeleton.joint_names == self.source_skeleton.joint_names
            and np.allclose(rig.skeleton.offsets_m, self.source_skeleton.offsets_m, atol=1e-9)
        )
        if not same:
            raise InputError(
                "motion is of another skeleton than this retargeter's (build one per skeleton)", rig.source or None
            )
        if self.joint_map.up is None and rig.up_axis != self.up_axis:
            raise InputError(
                f"motion's up axis {rig.up_axis!r} is not this retargeter's {self.up_axis!r}", rig.source or None
            )
        src_g, src_p = self.source_fk(rig)
        dev, dt = src_g.device, src_g.dtype
        ref = reference if reference is not None else self.reference_of(src_g, src_p)
        g = canonical_globals(
            src_g,
            src_p,
            self.idx,
            torch.as_tensor(self.smpl_rest_m, dtype=dt, device=dev),
            ref.src_ref_m,
            torch.as_tensor(ref.trunk_align, dtype=dt, device=dev),
            {k: torch.as_tensor(v, dtype=dt, device=dev) for k, v in ref.hinge_fallback.items()},
        )
        local = globals_to_locals(g, SMPL_PARENTS)
        hips = [self.idx[_J["left_hip"]], self.idx[_J["right_hip"]]]
        hip_centre = self.scale * src_p[:, hips].mean(1)
        rel = torch.as_tensor(self.smpl_hip_centre_rel_m, dtype=dt, device=dev)
        trans = (
            hip_centre - (g[:, 0] @ rel[:, None])[..., 0] - torch.as_tensor(self.smpl_rest_m[0], dtype=dt, device=dev)
        )
        ground = self.ground_offset_m(src_p, local, trans, rig.fps) if fit_ground else 0.0
        trans = trans + torch.tensor([0.0, ground, 0.0], dtype=dt, device=dev)
        lift = None
        if fit_ground:
            # Where a sole still dips below the floor (mocap feet do, by a few cm), lift the body.
            g_smpl, p_smpl = self.smpl_fk(local, trans)
            lift = ground_lift_m(lowest_sole_m(g_smpl, p_smpl, self.betas).min(dim=-1).values, rig.fps)
            trans = trans + lift[:, None] * torch.tensor([0.0, 1.0, 0.0], dtype=dt, device=dev)
        motion = Motion(
            poses=rotmat_to_rotvec(local).cpu().numpy(),
            betas=self.betas,
            trans=trans.cpu().numpy(),
            fps=rig.fps,
            source=rig.source,
        )
        return Retargeted(motion, self, ground, lift, ref)

    def smpl_fk(self, local: torch.Tensor, trans: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(T, 24, 3, 3) local rotations, (T, 3) trans -> global rotations (T, 24, 3, 3) and joint
        positions (T, 24, 3) on this SMPL shape."""
        return self.smpl_skeleton.forward(local, trans)

    def planted_sides(self, src_positions_m: torch.Tensor, fps: float) -> torch.Tensor:
        """(T, J, 3) source joints (SMPL axes) -> (T, 2) bool: left / right foot planted at the source."""
        planted = torch.zeros(src_positions_m.shape[0], 2, dtype=torch.bool, device=src_positions_m.device)
        for i, k in enumerate(FOOT_JOINTS):
            if self.idx[k] is not None:
                planted[:, i % 2] |= planted_mask(src_positions_m[:, [self.idx[k]]], fps)[:, 0]
        return planted

    def ground_offset_m(
        self, src_positions_m: torch.Tensor, local: torch.Tensor, trans: torch.Tensor, fps: float
    ) -> float:
        """Vertical shift putting the converted soles on the floor y = 0 where the source's feet are
        planted: GROUND_QUANTILE of the planted soles lies on it (mocap feet bob by a few cm while
        planted; the median would sink half of those frames into the floor)."""
        planted = self.planted_sides(src_positions_m, fps)
        if not planted.any():
            return 0.0
        g, pos = self.smpl_fk(local, trans)
        return float(-torch.quantile(lowest_sole_m(g, pos, self.betas)[planted], GROUND_QUANTILE))

    def to_rig(self, motion: Motion, fps: float | None = None) -> RigMotion:
        """The inverse map: SMPL motion on this SMPL shape -> motion of the source rig whose
        retargeting with ``rest_reference`` gives that SMPL motion back when it is canonical (what
        ``__call__`` returns). Trunk segments turn as SMPL's (the rest reference's trunk turn), the
        rest carry their rest alignment, so the rig's limbs point along SMPL's bones; unmapped
        source joints keep their rest orientation relative to their parent."""
        from shapecast.retarget.align import rest_alignment

        dt = torch.float64
        local = rotvec_to_rotmat(torch.as_tensor(motion.poses, dtype=dt))
        g = locals_to_globals(local, SMPL_PARENTS)
        rest = rest_alignment(self.smpl_rest_m, self.src_rest_m, self.idx)
        trunk = self.rest_reference.trunk_align[0]
        align = torch.as_tensor(np.stack([trunk if k in TRUNK_JOINTS else a for k, a in enumerate(rest)]), dtype=dt)
        by_source = {j: k for k, j in enumerate(self.idx) if j is not None}
        parents = self.source_skeleton.parents
        m = torch.as_tensor(self.rig_to_smpl, dtype=dt)
        src_g: list[torch.Tensor] = []
        for j, p in enumerate(parents):
            if j in by_source:
                k = by_source[j]
                src_g.append(m.T @ (g[:, k] @ align[k].T) @ m)
            else:
                src_g.append(src_g[p] if p >= 0 else m.T @ (g[:, 0] @ align[0].T) @ m)
        src_global = torch.stack(src_g, dim=1)
        src_local = globals_to_locals(src_global, parents)
        # Root: put the source's hip centre where the scaled-back SMPL hip centre is.
        trans = torch.as_tensor(motion.trans, dtype=dt)
        rel = torch.as_tensor(self.smpl_hip_centre_rel_m, dtype=dt)
        hip_centre = (
            trans + torch.as_tensor(self.smpl_rest_m[0], dtype=dt) + (g[:, 0] @ rel[:, None])[..., 0]
        ) / self.scale
        hips = [self.idx[_J["left_hip"]], self.idx[_J["right_hip"]]]
        # The hips' place relative to the root joint, from FK with the root at its rest offset.
        _, p0 = self.source_skeleton.forward(src_local, None)
        p0 = p0 @ m.T
        hip_rel = p0[:, hips].mean(1) - p0[:, 0]
        root_pos_smpl = hip_centre - hip_rel
        root_position = root_pos_smpl @ m - torch.as_tensor(self.source_skeleton.offsets_m[0], dtype=dt)
        return RigMotion(self.source_skeleton, src_local, root_position, fps or motion.fps, self.up_axis, motion.source)


def canonical_smpl_poses(poses, betas=None, skeleton: Skeleton | None = None):
    """(..., T, 24, 3) SMPL axis-angle of any origin (an AMASS fit, a video fit, a forecast) -> the
    same body's canonical pose, as retargeting gives it: SMPL's skeleton of ``betas`` taken as the
    source rig. Joint positions stay, except where the spine's bend is shared out anew; hinge axes
    are measured over each clip's T frames. Numpy in, numpy out; torch in, torch out (same dtype).
    ``skeleton``: that skeleton made beforehand (``smpl_skeleton(betas)``; tracing for ONNX cannot
    make it, it goes through numpy)."""
    is_numpy = not torch.is_tensor(poses)
    x = torch.as_tensor(np.asarray(poses) if is_numpy else poses)
    work = torch.float32 if x.device.type == "mps" else torch.float64  # MPS has no float64
    local = rotvec_to_rotmat(x.to(work))
    skeleton = smpl_skeleton(betas) if skeleton is None else skeleton
    g, p = skeleton.forward(local, None)
    rest_m = skeleton.rest_positions_m()
    rest = torch.as_tensor(rest_m, dtype=work, device=x.device)
    eye = torch.eye(3, dtype=work, device=x.device)
    fallback = {_J[n]: torch.as_tensor(a, dtype=work, device=x.device) for n, a in HINGE_REST_AXES.items()}
    canon = canonical_globals(g, p, list(range(24)), rest, rest_m, eye, fallback)
    out = rotmat_to_rotvec(globals_to_locals(canon, SMPL_PARENTS)).to(
        x.dtype if x.dtype.is_floating_point else torch.float32
    )
    return out.cpu().numpy() if is_numpy else out


def resolve_map(rig: RigMotion, joint_map: JointMap | None) -> JointMap:
    """The given map, else the reader's suggestion, else the shipped map that fits the skeleton, else
    the map inferred from its tree, names and motion (``detect_map``)."""
    if joint_map is not None:
        return joint_map
    hint = rig.meta.get("joint_map")
    if hint:
        candidate = builtin_map(hint)
        if candidate.matches(rig.skeleton):
            return candidate
    return detect_map(rig, rig.source or None)


def apply_map_unit(rig: RigMotion, joint_map: JointMap) -> RigMotion:
    """The rig in metres by the map's ``length_unit_m`` where it differs from the unit the reader used."""
    unit = rig.meta.get("file_unit_m")
    if joint_map.length_unit_m is None or unit is None or abs(unit - joint_map.length_unit_m) <= 1e-9 * unit:
        return rig
    return rig.rescaled(joint_map.length_unit_m / unit)


def retarget(
    rig: RigMotion, joint_map: JointMap | None = None, betas=None, reference: str | None = None
) -> tuple[RigMotion, Retargeted]:
    """Convert one rig motion to SMPL-24 with ``joint_map`` (default: the map the reader suggests, the
    shipped map that fits, else the inferred one). ``betas``: None (zero, SMPL's mean shape), (10,)
    values, or "fit" (fitted to the source's bone lengths, ``retarget.shape.fit_betas``);
    ``reference``: see ``Retargeter``. Returns the rig as converted (in the map's length unit) and
    the result."""
    jm = resolve_map(rig, joint_map)
    rig = apply_map_unit(rig, jm)
    if isinstance(betas, str):
        if betas != "fit":
            raise InputError(f"betas must be values or 'fit', got {betas!r}")
        from shapecast.retarget.shape import fit_betas

        betas = fit_betas(rig.skeleton, jm)
    return rig, Retargeter(rig.skeleton, jm, rig.up_axis, betas, rig.source or None, reference)(rig)
