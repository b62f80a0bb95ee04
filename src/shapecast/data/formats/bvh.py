"""BVH motion capture files -> ``RigMotion`` (any hierarchy, channel and rotation order).

- HIERARCHY: ``ROOT``/``JOINT`` blocks with ``OFFSET`` and ``CHANNELS``; ``End Site`` blocks become
  joints named ``<parent>_end`` without channels. Offsets are in the parent's frame.
- Rotation channels compose in the order listed: ``Zrotation Yrotation Xrotation`` gives
  R = Rz @ Ry @ Rx (degrees), any subset and order allowed; joints without rotation channels
  keep the identity. Position channels of the root give the root translation (added to its
  OFFSET). Other joints' position channels (MotionBuilder-style files write six channels on every
  joint) give the joint's offset from its parent at every frame, an axis without a channel keeping
  the OFFSET's value. Where they change over the frames they are kept per frame
  (``RigMotion.joint_offsets_m``; the skeleton takes their means), so forward kinematics is the
  file's: root motion carried by the child of a static root (a placeholder ``joint_Root`` at the
  origin whose ``Hips`` translate), root motion split between the two, and bones that truly
  stretch. Only the last warn: a joint below a rotating joint whose offset changes length.
- MOTION: ``Frames:``, ``Frame Time:`` (fps = 1 / frame time, rounded to an integer when the
  file's few printed digits are all that keeps it from one), one line of numbers per frame.
- BVH has no length unit: ``unit_m`` (metres per file unit; a joint map's ``length_unit_m``) is
  given, or guessed from the body's height (m, cm, mm, inches or CMU ASF units, 0.05644 m);
  ``meta["file_unit_m"]`` and ``meta["unit_guessed"]`` record which. The height is the animated
  body's largest extent (median over frames), whatever its up axis and rest pose, without joints far
  from the body (a static placeholder root the take walks away from); the up axis is taken to be +Y
  (the BVH convention) unless a joint map says otherwise (an inferred map reads it off the motion,
  ``shapecast.retarget.infer_map``).
Line endings LF or CRLF.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import torch

from shapecast.data.formats.rig import euler_rotmats_deg
from shapecast.data.motion import RigMotion
from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton

__all__ = ["read_bvh", "parse_bvh_hierarchy", "guess_length_unit_m", "BvhJoint"]

CMU_ASF_UNIT_M = 0.0254 / 0.45
# (lowest, highest) plausible extent of a person in each unit (up to 3.2 m: a prop held up), and metres per unit.
_UNIT_RANGES = (
    (0.8, 3.2, 1.0),
    (14.0, 46.0, CMU_ASF_UNIT_M),
    (30.0, 100.0, 0.0254),
    (80.0, 320.0, 0.01),
    (800.0, 3200.0, 0.001),
)
_CHANNELS = {"xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation"}
_KEYWORDS = {"ROOT", "JOINT", "OFFSET", "CHANNELS", "MOTION"}
"""Where a joint's name of several words ends at the latest (a missing "{" is reported, not read as
the name); its first word may be anything ("ROOT root")."""


class BvhJoint:
    """One parsed joint: name, parent index, offset (file units), channel names (as written)."""

    __slots__ = ("name", "parent", "offset", "channels")

    def __init__(self, name: str, parent: int, offset: np.ndarray, channels: list[str]):
        self.name, self.parent, self.offset, self.channels = name, parent, offset, channels


def _tokens(text: str) -> list[str]:
    return re.findall(r"[{}]|[^\s{}]+", text)


def parse_bvh_hierarchy(text: str, path: str | Path | None = None) -> tuple[list[BvhJoint], int]:
    """The HIERARCHY section -> (joints in file order, parents before children; token index of MOTION)."""
    tok = _tokens(text)
    if not tok or tok[0].upper() != "HIERARCHY":
        raise InputError("not a BVH file (no HIERARCHY header)", path)
    joints: list[BvhJoint] = []
    stack: list[int] = []
    i = 1

    def need(n: int) -> None:
        if i + n > len(tok):
            raise InputError("BVH hierarchy is truncated", path)

    while i < len(tok):
        t = tok[i].upper()
        if t == "MOTION":
            break
        if t in ("ROOT", "JOINT") or (t == "END" and i + 1 < len(tok) and tok[i + 1].upper() == "SITE"):
            if t == "ROOT" and joints:
                raise InputError("BVH files with several ROOT hierarchies are not supported", path)
            if t != "ROOT" and not stack:
                raise InputError(f"{tok[i]} outside the ROOT block", path)
            need(2)
            parent = stack[-1] if stack else -1
            # A name runs to the "{": 3ds Max Biped writes "JOINT Bip01 L Thigh".
            end = i + 2
            while end < len(tok) and tok[end] not in ("{", "}") and tok[end] not in _KEYWORDS:
                end += 1
            name = f"{joints[parent].name}_end" if t == "END" else " ".join(tok[i + 1 : end])
            i = end
            need(1)
            if tok[i] != "{":
                raise InputError(f"BVH joint {name}: expected '{{', found {tok[i]!r}", path)
            joints.append(BvhJoint(name, parent, np.zeros(3), []))
            stack.append(len(joints) - 1)
            i += 1
        elif t == "OFFSET":
            need(4)
            if not stack:
                raise InputError("OFFSET outside a joint", path)
            try:
                joints[stack[-1]].offset = np.array([float(v) for v in tok[i + 1 : i + 4]])
            except ValueError:
                raise InputError(f"BVH joint {joints[stack[-1]].name}: bad OFFSET {tok[i + 1 : i + 4]}", path) from None
            i += 4
        elif t == "CHANNELS":
            need(2)
            try:
                n = int(tok[i + 1])
            except ValueError:
                raise InputError(f"bad CHANNELS count {tok[i + 1]!r}", path) from None
            need(2 + n)
            names = tok[i + 2 : i + 2 + n]
            bad = [c for c in names if c.lower() not in _CHANNELS]
            if bad or not stack:
                raise InputError(f"BVH joint channels {bad or names} are not X/Y/Z position/rotation", path)
            joints[stack[-1]].channels = names
            i += 2 + n
        elif t == "}":
            if not stack:
                raise InputError("unbalanced '}' in BVH hierarchy", path)
            stack.pop()
            i += 1
        else:
            raise InputError(f"unexpected {tok[i]!r} in BVH hierarchy", path)
    if stack or i >= len(tok):
        raise InputError("BVH hierarchy is truncated (no MOTION section)", path)
    if not joints:
        raise InputError("BVH hierarchy has no joints", path)
    names = [j.name for j in joints]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"BVH joint names repeat: {', '.join(dup)}", path)
    return joints, i


def guess_length_unit_m(height_units: float) -> float | None:
    """Metres per unit for a standing rest skeleton ``height_units`` tall, or None if no unit fits."""
    fits = [unit for low, high, unit in _UNIT_RANGES if low <= height_units <= high]
    # inches and CMU ASF units overlap (30..46): CMU's is the far more common BVH source of such heights.
    return fits[0] if fits else None


_HEIGHT_FRAMES = 16
_FAR = 3.0  # a joint farther from the body's median joint than this many times the 90th percentile distance is not body


def body_joints(parents: tuple[int, ...]) -> list[int]:
    """The joints of the body: the subtree of the first joint with several children, below a chain of
    single-child placeholders (``Armature`` > ``joint_Root`` > ``Hips``: Hips and below)."""
    children: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    top = parents.index(-1)
    while len(children[top]) == 1:
        top = children[top][0]
    out, todo = [], [top]
    while todo:
        j = todo.pop()
        out.append(j)
        todo.extend(children[j])
    return sorted(out)


def body_height_units(positions: torch.Tensor, parents: tuple[int, ...]) -> float:
    """(T, J, 3) joint positions -> the body's height in their unit: the largest extent along an
    axis of its joints (``body_joints``) that lie near the others (a joint farther from the median
    joint than ``_FAR`` times the 90th percentile distance, e.g. a static root the take walks away
    from, is left out), median over up to ``_HEIGHT_FRAMES`` frames spread over the clip."""
    t = np.unique(np.linspace(0, positions.shape[0] - 1, _HEIGHT_FRAMES).round().astype(int))
    frames = positions[t][:, body_joints(parents)].numpy()
    heights = []
    for p in frames:
        d = np.linalg.norm(p - np.median(p, axis=0), axis=1)
        near = p[d <= _FAR * max(float(np.quantile(d, 0.9)), 1e-12)]
        heights.append(float(np.ptp(near, axis=0).max()))
    return float(np.median(heights))


def _fps(frame_time: float, path) -> float:
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise InputError(f"BVH Frame Time must be > 0, got {frame_time}", path)
    fps = 1.0 / frame_time
    return float(round(fps)) if abs(fps - round(fps)) < 1e-4 * fps else fps


def read_bvh(path: str | Path, unit_m: float | None = None) -> RigMotion:
    """A BVH file -> RigMotion (offsets and root positions in metres, local rotations column-convention)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise InputError("not a text file (BVH expected)", path) from None
    joints, motion_at = parse_bvh_hierarchy(text, path)
    head = re.search(r"MOTION\s+Frames:\s*(\S+)\s+Frame\s+Time:\s*(\S+)", text, re.IGNORECASE)
    if head is None:
        raise InputError("BVH MOTION section lacks 'Frames:' / 'Frame Time:'", path)
    try:
        frames, frame_time = int(head[1]), float(head[2])
    except ValueError:
        raise InputError(f"bad BVH frame count or frame time ({head[1]!r}, {head[2]!r})", path) from None
    fps = _fps(frame_time, path)
    width = sum(len(j.channels) for j in joints)
    try:
        values = np.array(text[head.end() :].split(), dtype=np.float64)
    except ValueError:
        raise InputError("BVH motion data contains text that is not a number", path) from None
    if frames < 1:
        raise InputError("BVH file has no frames", path)
    if values.size < frames * width:
        raise InputError(
            f"BVH motion is truncated: {values.size // max(width, 1)} of {frames} frames ({width} channels each)", path
        )
    if values.size > frames * width:
        raise InputError(f"BVH motion has {values.size} numbers, more than {frames} frames x {width} channels", path)
    data = values.reshape(frames, width)
    if not np.isfinite(data).all():
        raise InputError("BVH motion contains NaN or Inf", path)

    offsets = np.stack([j.offset for j in joints])
    names, parents = tuple(j.name for j in joints), tuple(j.parent for j in joints)
    rot = torch.eye(3, dtype=torch.float64).repeat(frames, len(joints), 1, 1)
    root_pos = torch.zeros(frames, 3, dtype=torch.float64)
    per_frame = np.tile(offsets, (frames, 1, 1))  # (T, J, 3) each joint's offset at every frame
    animated_offsets, turning = [], np.zeros(len(joints), bool)
    col = 0
    for ji, j in enumerate(joints):
        lower = [c.lower() for c in j.channels]
        cols = {c: col + k for k, c in enumerate(lower)}
        rot_axes = "".join(c[0] for c in lower if c.endswith("rotation"))
        if rot_axes:
            angles = data[:, [cols[f"{a}rotation"] for a in rot_axes]]
            rot[:, ji] = euler_rotmats_deg(rot_axes, torch.as_tensor(angles))
            turning[ji] = bool(np.ptp(angles, axis=0).max() > 1e-6)
        pos_axes = [a for a in "xyz" if f"{a}position" in cols]
        if pos_axes:
            pos = np.zeros((frames, 3)) if j.parent < 0 else per_frame[:, ji].copy()
            for a in pos_axes:
                pos[:, "xyz".index(a)] = data[:, cols[f"{a}position"]]
            if j.parent < 0:
                root_pos = torch.as_tensor(pos)
            else:
                per_frame[:, ji] = pos
                offsets[ji] = pos.mean(axis=0)
                if np.abs(pos - offsets[ji]).max() > 0:
                    animated_offsets.append(ji)
        col += len(j.channels)

    joint_offsets = None
    if animated_offsets:
        joint_offsets = torch.as_tensor(per_frame)
        _, positions = Skeleton(path.stem, names, parents, offsets).forward(rot, root_pos, joint_offsets)
        scale = body_height_units(positions, parents)
        moved = [ji for ji in animated_offsets if np.abs(per_frame[:, ji] - offsets[ji]).max() > 1e-6 * scale]
        if not moved:  # constant up to the printed digits: simply the bones' offsets
            joint_offsets = None
        else:
            _warn_stretching(path, joints, per_frame, moved, turning, scale)
    else:
        _, positions = Skeleton(path.stem, names, parents, offsets).forward(rot, root_pos)

    guessed = unit_m is None
    if guessed:
        height = body_height_units(positions, parents)
        unit_m = guess_length_unit_m(height)
        if unit_m is None:
            raise InputError(
                f"cannot tell this BVH's length unit from its body's height ({height:.3g} units); give the unit (map "
                "length_unit_m)",
                path,
            )
    if not unit_m > 0:
        raise InputError(f"length unit must be > 0, got {unit_m}", path)
    skeleton = Skeleton(path.stem, names, parents, offsets * unit_m, {"format": "bvh"})
    meta = {
        "file_unit_m": unit_m,
        "unit_guessed": guessed,
        "frame_time_s": frame_time,
        "channels": {j.name: j.channels for j in joints},
    }
    return RigMotion(
        skeleton,
        rot,
        root_pos * unit_m,
        fps,
        "y",
        str(path),
        meta,
        joint_offsets_m=None if joint_offsets is None else joint_offsets * unit_m,
    )


def _warn_stretching(
    path: Path, joints: list[BvhJoint], per_frame: np.ndarray, moved: list[int], turning: np.ndarray, scale: float
) -> None:
    """Warn about the joints whose animated offset changes length below a rotating joint and that
    carry other joints: bones that stretch. An offset animated below static joints only (a
    placeholder root's child carrying the root motion) is the body's path, not a bone; an animated
    leaf (an IK target, a jiggle bone) moves nothing else."""
    stretching = []
    parents = {j.parent for j in joints if j.channels}  # End Sites carry nothing
    for ji in (j for j in moved if j in parents):
        above, p = [], joints[ji].parent
        while p >= 0:
            above.append(p)
            p = joints[p].parent
        length = np.linalg.norm(per_frame[:, ji], axis=1)
        if turning[above].any() and np.ptp(length) > 1e-4 * scale:
            stretching.append(f"{joints[ji].name} ({np.ptp(length):.3g})")
    if stretching:
        warnings.warn(
            f"{path.name}: per-frame translation channels stretch the bones of {', '.join(stretching)} (range of the "
            "bone length, file units); the joints are placed as the file says",
            stacklevel=3,
        )
