"""Writing BVH: any ``RigMotion``, and SMPL motion as the SMPL-24 skeleton of its own betas.

The file is what ``read_bvh`` reads back exactly (and what other BVH readers expect):

- HIERARCHY: the rig's joints in order; a leaf joint named ``<parent>_end`` is an ``End Site``
  (the reader's own naming), any other leaf gets an End Site a quarter of its bone further on.
  OFFSETs are the rest offsets; the root's OFFSET is 0 0 0 and its position channels hold the root
  joint's world position, so readers that add the root OFFSET to its channels (shapecast, bvhio)
  and readers that take the channels in its place (Blender) agree.
- Channels: the root ``Xposition Yposition Zposition Zrotation Yrotation Xrotation``, every other
  joint ``Zrotation Yrotation Xrotation``: R = Rz @ Ry @ Rx in degrees, each angle unwrapped over
  the frames so that tools interpolating between keys do not spin.
- MOTION: ``Frame Time`` = 1 / fps; lengths in ``unit_m`` metres per file unit (1.0: metres, what
  Blender's importer takes at scale 1; 0.01: centimetres, what Maya and MotionBuilder expect).

SMPL motion (``smpl_rig``) is written in shapecast's world, Y up and the body facing +Z: the BVH
convention, which Blender's importer (its defaults: forward -Z, up Y) turns into Blender's Z up with
the body facing -Y, the front view (docs/interop.md records the check).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from shapecast.data.motion import Motion, RigMotion
from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton

__all__ = ["write_bvh", "smpl_rig", "export_bvh", "SMPL_END_SITES_M"]

# Bone tips Blender draws for SMPL's leaves (in the leaf's rest frame, metres): top of the head,
# the toes' tips, the fingers' tips. No motion depends on them.
SMPL_END_SITES_M = {"head": (0.0, 0.2, 0.0), "left_foot": (0.0, 0.0, 0.06), "right_foot": (0.0, 0.0, 0.06)}
_SMPL_FINGERS_M = 0.08  # hand joint (knuckles) to fingertips, along wrist -> hand
_ROOT_CHANNELS = "Xposition Yposition Zposition Zrotation Yrotation Xrotation"
_CHANNELS = "Zrotation Yrotation Xrotation"


def _euler_zyx_deg(rotmats: torch.Tensor) -> np.ndarray:
    """(T, 3, 3) -> (T, 3) angles (z, y, x) in degrees with R = Rz @ Ry @ Rx, unwrapped over T."""
    with warnings.catch_warnings():  # at gimbal lock scipy sets x to 0: still the same rotation
        warnings.filterwarnings("ignore", message="Gimbal lock")
        angles = Rotation.from_matrix(rotmats.detach().cpu().double().numpy()).as_euler("ZYX")
    return np.degrees(np.unwrap(angles, axis=0))


def _is_end_site(skeleton: Skeleton, j: int) -> bool:
    p = skeleton.parents[j]
    return p >= 0 and not skeleton.children(j) and skeleton.joint_names[j] == f"{skeleton.joint_names[p]}_end"


def write_bvh(path: str | Path, rig: RigMotion, unit_m: float = 1.0, decimals: int = 6) -> Path:
    """Write ``rig`` to ``path`` (.bvh) with lengths in ``unit_m`` metres per unit; see the module docstring."""
    if not unit_m > 0:
        raise InputError(f"BVH length unit must be > 0 m, got {unit_m}", path)
    sk = rig.skeleton
    if sk.parents.count(-1) != 1:
        raise InputError(f"a BVH file holds one hierarchy; this skeleton has {sk.parents.count(-1)} roots", path)
    ends = {j for j in range(sk.num_joints) if _is_end_site(sk, j)}
    offsets = sk.offsets_m / unit_m
    fmt = f"{{:.{decimals}f}}"

    lines = ["HIERARCHY"]
    order: list[int] = []  # the joints in the order their blocks are written (depth first): the channel order

    def numbers(v: np.ndarray) -> str:
        return " ".join(fmt.format(x) for x in v)

    def block(j: int, depth: int) -> None:
        pad = "  " * depth
        order.append(j)
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {sk.joint_names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {numbers(np.zeros(3) if depth == 0 else offsets[j])}")
        lines.append(f"{pad}  CHANNELS {f'6 {_ROOT_CHANNELS}' if depth == 0 else f'3 {_CHANNELS}'}")
        kids = sk.children(j)
        tips = [offsets[c] for c in kids if c in ends]
        if not kids:  # a leaf that is a joint: BVH readers want a tip
            tips.append(offsets[j] / 4 if depth else np.array([0.0, 0.1 / unit_m, 0.0]))
        for c in kids:
            if c not in ends:
                block(c, depth + 1)
        for tip in tips:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {numbers(tip)}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    block(0, 0)
    root_m = rig.root_position_m.double().cpu().numpy() + sk.offsets_m[0]
    values = np.concatenate([root_m / unit_m, *(_euler_zyx_deg(rig.local_rotmats[:, j]) for j in order)], axis=1)
    lines += ["MOTION", f"Frames: {rig.num_frames}", f"Frame Time: {1.0 / rig.fps:.10g}"]
    row = " ".join([fmt] * values.shape[1])
    lines += [row.format(*v) for v in values]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)


def smpl_rig(motion: Motion) -> RigMotion:
    """SMPL motion -> the RigMotion of SMPL-24 with the motion's betas (rest offsets from the body
    model, ``shapecast.body.smpl_skeleton``) and end sites at the leaves, in shapecast's world."""
    from shapecast.body.smpl import smpl_skeleton

    body = smpl_skeleton(motion.betas)
    names, parents, offsets = list(body.joint_names), list(body.parents), list(body.offsets_m)
    tips = dict(SMPL_END_SITES_M)
    for side in ("left", "right"):
        bone = body.offsets_m[body.index(f"{side}_hand")]
        tips[f"{side}_hand"] = tuple(bone / np.linalg.norm(bone) * _SMPL_FINGERS_M)
    for leaf, tip in tips.items():
        names.append(f"{leaf}_end")
        parents.append(body.index(leaf))
        offsets.append(np.asarray(tip, np.float64))
    skeleton = Skeleton("smpl24", tuple(names), tuple(parents), np.stack(offsets), dict(body.meta))
    t = motion.num_frames
    local = torch.eye(3, dtype=torch.float64).repeat(t, len(names), 1, 1)
    local[:, :24] = rotvec_to_rotmat(torch.as_tensor(np.asarray(motion.poses), dtype=torch.float64))
    trans = np.zeros((t, 3)) if motion.trans is None else np.asarray(motion.trans, np.float64)
    return RigMotion(skeleton, local, torch.as_tensor(trans), motion.fps, "y", motion.source, predicted_from=motion.predicted_from)


def export_bvh(motion: Motion, path: str | Path, unit_m: float = 1.0, split_predicted: bool = False) -> list[tuple[Path, int, int]]:
    """Write SMPL ``motion`` as BVH: one take at ``path``, or with ``split_predicted`` two,
    ``<stem>_observed.bvh`` (frames before ``predicted_from``) and ``<stem>_predicted.bvh`` (from
    it on). Returns [(path, first frame, frame count)] of the files written."""
    path = Path(path)
    if path.suffix.lower() != ".bvh":
        raise InputError("the output must end in .bvh", path)
    rig = smpl_rig(motion)
    if not split_predicted:
        return [(write_bvh(path, rig, unit_m), 0, rig.num_frames)]
    start = motion.predicted_from
    if start is None:
        raise InputError("--split-predicted: this motion has no predicted frames (no predicted_from)", motion.source or None)
    if not 0 < start < rig.num_frames:
        raise InputError(f"--split-predicted: predicted_from is {start} of {rig.num_frames} frames, so one take would be empty", motion.source or None)
    takes = [(path.with_name(f"{path.stem}_observed.bvh"), 0, start), (path.with_name(f"{path.stem}_predicted.bvh"), start, rig.num_frames - start)]
    return [(write_bvh(p, rig.slice(first, first + n), unit_m), first, n) for p, first, n in takes]
