"""Writing BVH: any ``RigMotion``, and SMPL motion as the SMPL-24 skeleton of its own betas.

The file is what ``read_bvh`` reads back exactly (and what other BVH readers expect):

- HIERARCHY: the rig's joints in order; a leaf joint named ``<parent>_end`` with a constant
  offset is an ``End Site`` (the reader's own naming), any other leaf gets an End Site a quarter of
  its bone further on. OFFSETs are the skeleton's offsets (with per-frame offsets,
  ``RigMotion.joint_offsets_m``, their means); the root's OFFSET is 0 0 0 and its position channels
  hold the root joint's world position, so readers that add the root OFFSET to its channels
  (shapecast, bvhio) and readers that take the channels in its place (Blender) agree.
- Channels: the root ``Xposition Yposition Zposition`` and three rotations, every other joint
  three rotations; with ``position_channels="all"`` every joint also has the position channels
  (MotionBuilder's six), and a joint whose offset changes over the frames always has them: they
  hold its offset from its parent at every frame, in place of its OFFSET. Rotations in the order
  ``rotation_order`` ("ZYX": ``Zrotation Yrotation Xrotation``, R = Rz @ Ry @ Rx; one order for
  the file or one per joint name), degrees, each angle unwrapped over the frames so that tools
  interpolating between keys do not spin.
- MOTION: ``Frame Time`` = 1 / fps; lengths in ``unit_m`` metres per file unit (1.0: metres, what
  Blender's importer takes at scale 1; 0.01: centimetres, what Maya and MotionBuilder expect),
  ``length_decimals`` decimals (default: ``decimals``, the angles').

SMPL motion (``smpl_rig``) is written in shapecast's world, Y up and the body facing +Z: the BVH
convention, which Blender's importer (its defaults: forward -Z, up Y) turns into Blender's Z up with
the body facing -Y, the front view (docs/interop.md records the check).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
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
_POSITION_CHANNELS = "Xposition Yposition Zposition"
DEFAULT_ROTATION_ORDER = "ZYX"


def _euler_deg(rotmats: torch.Tensor, order: str) -> np.ndarray:
    """(T, 3, 3) -> (T, 3) angles in degrees about the axes of ``order`` ("ZYX": R = Rz @ Ry @ Rx,
    the first turning outermost), unwrapped over T."""
    with warnings.catch_warnings():  # at gimbal lock scipy sets the last angle to 0: still the same rotation
        warnings.filterwarnings("ignore", message="Gimbal lock")
        angles = Rotation.from_matrix(rotmats.detach().cpu().double().numpy()).as_euler(order.upper())
    return np.degrees(np.unwrap(angles, axis=0))


def _check_order(order: str, path) -> str:
    if sorted(order.upper()) != ["X", "Y", "Z"]:
        raise InputError(f"a BVH rotation order names each of X, Y, Z once (e.g. ZXY), got {order!r}", path)
    return order.upper()


def _joint_offsets_m(rig: RigMotion) -> np.ndarray:
    """(T, J, 3) every joint's offset from its parent at every frame, metres."""
    if rig.joint_offsets_m is not None:
        return rig.joint_offsets_m.double().cpu().numpy()
    return np.broadcast_to(rig.skeleton.offsets_m, (rig.num_frames, *rig.skeleton.offsets_m.shape))


def _is_end_site(skeleton: Skeleton, j: int, animated: np.ndarray) -> bool:
    p = skeleton.parents[j]
    return (
        p >= 0
        and not skeleton.children(j)
        and not animated[j]
        and skeleton.joint_names[j] == f"{skeleton.joint_names[p]}_end"
    )


def write_bvh(
    path: str | Path,
    rig: RigMotion,
    unit_m: float = 1.0,
    decimals: int = 6,
    rotation_order: str | Mapping[str, str] = DEFAULT_ROTATION_ORDER,
    position_channels: str = "root",
    length_decimals: int | None = None,
) -> Path:
    """Write ``rig`` to ``path`` (.bvh) with lengths in ``unit_m`` metres per unit; see the module
    docstring. ``rotation_order``: one order for every joint, or joint name -> order (joints not
    named: "ZYX"); ``position_channels``: "root" or "all"."""
    if not unit_m > 0:
        raise InputError(f"BVH length unit must be > 0 m, got {unit_m}", path)
    if position_channels not in ("root", "all"):
        raise InputError(f"position_channels must be 'root' or 'all', got {position_channels!r}", path)
    sk = rig.skeleton
    if sk.parents.count(-1) != 1:
        raise InputError(f"a BVH file holds one hierarchy; this skeleton has {sk.parents.count(-1)} roots", path)
    orders = {
        n: _check_order(
            rotation_order.get(n, DEFAULT_ROTATION_ORDER) if isinstance(rotation_order, Mapping) else rotation_order,
            path,
        )
        for n in sk.joint_names
    }
    length_decimals = decimals if length_decimals is None else length_decimals
    per_frame = _joint_offsets_m(rig) / unit_m  # (T, J, 3) file units
    offsets = sk.offsets_m / unit_m
    animated = np.ptp(per_frame, axis=0).max(axis=1) > 0.5 * 10.0**-length_decimals  # changes the printed digits
    ends = {j for j in range(sk.num_joints) if _is_end_site(sk, j, animated)}
    fmt, length_fmt = f"{{:.{decimals}f}}", f"{{:.{length_decimals}f}}"

    lines = ["HIERARCHY"]
    columns: list[np.ndarray] = []  # (T, k) per joint, in the order of the blocks (depth first): the channel order
    formats: list[str] = []

    def numbers(v: np.ndarray) -> str:
        return " ".join(length_fmt.format(x) for x in v)

    def block(j: int, depth: int) -> None:
        pad = "  " * depth
        rotations = " ".join(f"{a}rotation" for a in orders[sk.joint_names[j]])
        moves = depth == 0 or position_channels == "all" or animated[j]
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {sk.joint_names[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {numbers(np.zeros(3) if depth == 0 else offsets[j])}")
        lines.append(f"{pad}  CHANNELS {f'6 {_POSITION_CHANNELS} {rotations}' if moves else f'3 {rotations}'}")
        if moves:  # the root: its joint's world position; any other joint: its offset at every frame
            root_m = rig.root_position_m.double().cpu().numpy() / unit_m
            columns.append(per_frame[:, j] + root_m if depth == 0 else per_frame[:, j])
            formats.extend([length_fmt] * 3)
        columns.append(_euler_deg(rig.local_rotmats[:, j], orders[sk.joint_names[j]]))
        formats.extend([fmt] * 3)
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
    values = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {rig.num_frames}", f"Frame Time: {1.0 / rig.fps:.10g}"]
    row = " ".join(formats)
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
    return RigMotion(
        skeleton, local, torch.as_tensor(trans), motion.fps, "y", motion.source, predicted_from=motion.predicted_from
    )


def export_bvh(
    motion: Motion, path: str | Path, unit_m: float = 1.0, split_predicted: bool = False
) -> list[tuple[Path, int, int]]:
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
        raise InputError(
            "--split-predicted: this motion has no predicted frames (no predicted_from)", motion.source or None
        )
    if not 0 < start < rig.num_frames:
        raise InputError(
            f"--split-predicted: predicted_from is {start} of {rig.num_frames} frames, so one take would be empty",
            motion.source or None,
        )
    takes = [
        (path.with_name(f"{path.stem}_observed.bvh"), 0, start),
        (path.with_name(f"{path.stem}_predicted.bvh"), start, rig.num_frames - start),
    ]
    return [(write_bvh(p, rig.slice(first, first + n), unit_m), first, n) for p, first, n in takes]
