"""A rig zoo built from real motion: real takes rewritten, exactly, into the rigs production tools export.

Every zoo rig moves exactly as its original take (its forward kinematics gives the original's world
joint positions, turned into the rig's world axes, to float64 rounding), so the right retargeting
answer is known: the original take's own conversion. The rewrites, each exact:

- **naming and hierarchy** of a tool's convention (``zoo_conventions.CONVENTIONS``): every joint of
  the take renamed by its role; joints the tool has and the take lacks inserted into the chain
  with a constant offset and no rotation; its twist / share bones as leaves; its IK chains.
- **clutter** (``CLUTTER``): added joints that never move an original one: five-finger hands, eyes,
  jaw and tongue, toes, breasts (their translation animated), twist / roll / corrective bones as
  leaves and in the chain, a prop under the right hand (a 0.9 m chain), IK and pole targets
  following the feet, hands, knees and elbows (animated translations: those joints' exact world
  positions), several top-level children of the root.
- a **placeholder root** above the hips (static at the origin, no rotation), the root motion then
  in the hips' translation, which changes every frame.
- **rest frames**: a constant frame change Q_j per joint. With G_j the original global rotation and
  W the world-axis change, the rewritten rig has G'_j = W G_j Q_j, offsets o'_c = Q_parent^T o_c,
  local rotations L'_j = Q_parent^T L_j Q_j (root: W L_root Q_root, root position W p). The take's
  own rest turned into the rig's world is Q_j = W^T; "apose": Q_j = A W^T on the arms, A turning
  each arm's rest 45 degrees below horizontal; "local_x": each joint's longest child offset along
  its local +x, rolled at random (as MotionBuilder writes ``Spine 15.7 0 0``; the standing pose then
  exists only in the rotation channels).
- **world and file**: the tool's up axis (W: Y up -> Z up for Unreal, Blender, Vicon), unit and
  Euler channel order; the messy variant writes six channels on every joint.

Per convention the zoo has its own export (its naming, hierarchy, rest, up axis, unit, channel
order, twist bones and the clutter its exports carry) and a messy variant (all clutter, six
channels everywhere, a placeholder root with the root motion on its child, rest offsets along
local +x, a unit cycling through mm / cm / inch / m): 24 rigs over 5 real takes.
"""

from __future__ import annotations

import json
import re
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from shapecast.data.formats.bvh_write import write_bvh
from shapecast.data.motion import RigMotion
from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.align import shortest_arc, up_axis_matrix
from shapecast.retarget.core import resolve_map
from shapecast.retarget.sources import read_rig
from shapecast.retarget.zoo_conventions import CONVENTIONS, FINGERS, TAKE_ROLES, TAKES, Convention

__all__ = [
    "ZooRig",
    "ZooSpec",
    "build_zoo",
    "zoo_specs",
    "build_rig",
    "original_take",
    "write_zoo",
    "position_error_m",
    "world_matrix",
    "CLUTTER",
    "UNITS_M",
]

CLUTTER = ("fingers", "face", "toes", "breasts", "twists", "props", "ik", "top")
UNITS_M = {"mm": 0.001, "cm": 0.01, "inch": 0.0254, "m": 1.0}
MESSY_UNITS = ("mm", "cm", "inch", "m")
_SIDES = (
    ("left", dict(Left="Left", L="L", l="l", left="left"), 1.0),
    ("right", dict(Left="Right", L="R", l="r", left="right"), -1.0),
)
_UP, _FORWARD = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])  # the takes' rest axes: x left, y up, z forward
_A_POSE_DEG = 45.0


@dataclass(frozen=True, eq=False)
class ZooRig:
    """One zoo rig.

    name (``cc4``, ``cc4_messy``); convention (``zoo_conventions.Convention.key``); take: the
    original's path under ../shared/data; first_frame: where in the take its frames start; rig: the
    rewritten motion (metres, its own world axes ``up``); unit_m: metres per unit of its file; up:
    "y" or "z"; expected_map: SMPL joint -> the zoo joint that is the renamed joint the original's
    own map (``shapecast.retarget.core.resolve_map``) names; notes: the rewrites it carries;
    renamed: original joint -> zoo joint; rotation_order: zoo joint -> its BVH rotation channel
    order; position_channels: "root" or "all" (six channels on every joint)."""

    name: str
    convention: str
    take: str
    first_frame: int
    rig: RigMotion
    unit_m: float
    up: str
    expected_map: dict[str, str]
    notes: str
    renamed: dict[str, str]
    rotation_order: dict[str, str]
    position_channels: str

    @property
    def unit(self) -> str:
        return _unit_name(self.unit_m)


def _unit_name(unit_m: float) -> str:
    return next(k for k, v in UNITS_M.items() if abs(v - unit_m) < 1e-12)


@dataclass(frozen=True)
class ZooSpec:
    """What one zoo rig is: its name, convention, take (path under ../shared/data), whether it is the
    messy variant, its file unit."""

    name: str
    convention: Convention
    take: str
    messy: bool
    unit_m: float


def zoo_specs() -> list[ZooSpec]:
    """The 24 rigs: per convention its own export and its messy variant, the takes cycled over them
    (so each take is used 4-5 times and no convention has one take twice), messy units cycling
    mm / cm / inch / m."""
    specs = []
    for i, conv in enumerate(CONVENTIONS):
        specs.append(ZooSpec(conv.key, conv, TAKES[(2 * i) % len(TAKES)], False, conv.unit_m))
        unit = UNITS_M[MESSY_UNITS[i % len(MESSY_UNITS)]]
        specs.append(ZooSpec(f"{conv.key}_messy", conv, TAKES[(2 * i + 1) % len(TAKES)], True, unit))
    return specs


def original_take(shared_data: str | Path, take: str) -> RigMotion:
    """The original take ``take`` (a path under ``shared_data``, e.g. ``cmu-bvh/01_01.bvh``) as read."""
    return read_rig(Path(shared_data) / take)


def world_matrix(up: str) -> np.ndarray:
    """(3, 3) W taking the takes' Y-up world to a world whose up axis is ``up``."""
    return up_axis_matrix(up).T


class _Tree:
    """A rig being rewritten, in the take's world axes, metres. Per joint: name, parent index, local
    offset ((3,) constant or (T, 3)), local rotation (None: identity, or (T, 3, 3)), and its world
    rotation (T, 3, 3) and position (T, 3), kept so that added joints can follow others exactly."""

    def __init__(self, rig: RigMotion):
        g, x = (a.double().numpy() for a in rig.forward())
        offsets = (
            rig.skeleton.offsets_m
            if rig.joint_offsets_m is None
            else rig.joint_offsets_m.double().numpy().transpose(1, 0, 2)
        )
        self.frames = rig.num_frames
        self.names = list(rig.skeleton.joint_names)
        self.parent = list(rig.skeleton.parents)
        self.offset = [np.array(o) for o in offsets]
        self.rot = [rig.local_rotmats[:, j].double().numpy() for j in range(len(self.names))]
        self.g, self.x = list(g.transpose(1, 0, 2, 3)), list(x.transpose(1, 0, 2))
        self.root_position = rig.root_position_m.double().numpy()

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parent) if p == j]

    def mean_offset(self, j: int) -> np.ndarray:
        return self.offset[j] if self.offset[j].ndim == 1 else self.offset[j].mean(0)

    def bone(self, start: str, end: str) -> np.ndarray:
        """(3,) from joint ``start`` to its descendant ``end`` at rest (every joint frame is the
        take's world there): the bone a twist bone turns about, a hand's direction."""
        j, out = self.index(end), np.zeros(3)
        while j != self.index(start):
            if j < 0:
                raise ValueError(f"zoo: {end!r} is not below {start!r}")
            out, j = out + self.mean_offset(j), self.parent[j]
        return out

    def add(self, name: str, parent: str, offset, rot: np.ndarray | None = None) -> str:
        """A new leaf under ``parent``: offset (3,) or (T, 3), rotation None or (T, 3, 3)."""
        if name in self.names:
            raise ValueError(f"zoo: joint {name!r} exists")
        p = self.index(parent)
        offset = np.asarray(offset, np.float64)
        self.names.append(name)
        self.parent.append(p)
        self.offset.append(offset)
        self.rot.append(rot)
        self.g.append(self.g[p] if rot is None else self.g[p] @ rot)
        self.x.append(self.x[p] + (self.g[p] @ np.broadcast_to(offset, (self.frames, 3))[..., None])[..., 0])
        return name

    def follow(self, name: str, parent: str, target: str) -> str:
        """A new joint under ``parent`` at ``target``'s world position and orientation, every frame."""
        p, t = self.index(parent), self.index(target)
        gt = self.g[p].transpose(0, 2, 1)
        return self.add(name, parent, np.einsum("tij,tj->ti", gt, self.x[t] - self.x[p]), gt @ self.g[t])

    def insert(self, name: str, parent: str, children: tuple[str, ...], fraction: float) -> str:
        """A joint between ``parent`` and ``children`` at ``fraction`` of the first child's offset, no rotation."""
        kids = [self.index(c) for c in children]
        offset = fraction * self.mean_offset(kids[0])
        self.add(name, parent, offset)
        for c in kids:
            self.parent[c] = len(self.names) - 1
            self.offset[c] = self.offset[c] - offset
        return name

    def add_root(self, name: str) -> None:
        """A static root at the origin above the present one, whose root motion becomes its offset."""
        old = self.parent.index(-1)
        self.offset[old] = self.root_position + self.offset[old]
        self.root_position = np.zeros_like(self.root_position)
        self.names.append(name)
        self.parent.append(-1)
        self.offset.append(np.zeros(3))
        self.rot.append(None)
        self.g.append(np.broadcast_to(np.eye(3), (self.frames, 3, 3)))
        self.x.append(np.zeros((self.frames, 3)))
        self.parent[old] = len(self.names) - 1

    def to_rig(self, name: str, fps: float) -> RigMotion:
        """The rig (depth first, children in the order they came), in the take's world axes."""
        order: list[int] = []
        todo = [self.parent.index(-1)]
        while todo:
            j = todo.pop()
            order.append(j)
            todo.extend(reversed(self.children(j)))
        new = {j: k for k, j in enumerate(order)}
        per_frame = np.stack([np.broadcast_to(self.offset[j], (self.frames, 3)) for j in order], axis=1)
        local = np.stack(
            [np.broadcast_to(np.eye(3), (self.frames, 3, 3)) if self.rot[j] is None else self.rot[j] for j in order],
            axis=1,
        )
        parents = tuple(new[self.parent[j]] if self.parent[j] >= 0 else -1 for j in order)
        skeleton = Skeleton(name, tuple(self.names[j] for j in order), parents, per_frame.mean(0), {"format": "zoo"})
        animated = any(self.offset[j].ndim == 2 for j in order)
        return RigMotion(
            skeleton,
            torch.as_tensor(local.copy()),
            torch.as_tensor(self.root_position.copy()),
            fps,
            "y",
            f"zoo:{name}",
            {"zoo": name},
            joint_offsets_m=torch.as_tensor(per_frame.copy()) if animated else None,
        )


def _swing(
    axis: np.ndarray,
    frames: int,
    fps: float,
    amplitude: float,
    bias: float = 0.0,
    period_s: float = 1.3,
    phase: float = 0.0,
) -> np.ndarray:
    """(T, 3, 3) rotations about ``axis`` by bias + amplitude sin(2 pi t / period + phase): animated clutter."""
    angle = bias + amplitude * np.sin(2 * np.pi * np.arange(frames) / fps / period_s + phase)
    return Rotation.from_rotvec(angle[:, None] * axis / np.linalg.norm(axis)).as_matrix()


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _style(conv: Convention, word: str, side: dict[str, str] | None = None) -> str:
    """A clutter joint's name in the convention's style: ``word`` CamelCase ("BigToe1")."""
    parts = re.findall(r"[A-Z]+(?![a-z])|[A-Z][a-z]*\d*|\d+", word)
    words = {"Word": word, "word": "_".join(p.lower() for p in parts), "camel": parts[0].lower() + "".join(parts[1:])}
    return conv.style[0].format(**side, **words) if side is not None else conv.style[1].format(**words)


def _chain(
    tree: _Tree,
    parent: str,
    names: list[str],
    offsets: list[np.ndarray],
    rots: list[np.ndarray | None],
    tip: np.ndarray | None,
) -> bool:
    """Joints ``names`` one below the other from ``parent`` (an End Site ``tip`` below the last);
    nothing where the first exists (the take or the tool has it already). True if added."""
    if names[0] in tree or parent not in tree:
        return False
    for name, offset, rot in zip(names, offsets, rots):
        parent = tree.add(name, parent, offset, rot)
    if tip is not None:
        tree.add(f"{parent}_end", parent, tip)
    return True


def _fingers(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """Five fingers (three segments and a tip) under each hand the take lacks them on, curling."""
    template, finger_words, segments = conv.fingers
    for side, keys, _ in _SIDES:
        hand = conv.names[f"{side}.hand"]
        along = _unit(tree.bone(conv.names[f"{side}.forearm"], hand))
        across = (
            _unit(_FORWARD - (_FORWARD @ along) * along)
            if abs(_FORWARD @ along) < 0.9
            else _unit(_UP - (_UP @ along) * along)
        )
        curl = np.cross(along, across)
        for k, (finger, word) in enumerate(zip(FINGERS, finger_words)):
            direction = _unit(along + across) if finger == "thumb" else along
            base = (
                0.025 * (along + across) if finger == "thumb" else 0.085 * along + (0.026 - 0.0175 * (k - 1)) * across
            )
            lengths = (0.035, 0.03, 0.025) if finger == "thumb" else (0.04, 0.025, 0.02)
            segs = [template.format(**keys, Finger=word, Seg=s) for s in segments]
            rots = [_swing(curl, tree.frames, fps, 0.25, 0.3, phase=0.4 * k + s) for s in range(3)]
            _chain(tree, hand, segs, [base] + [lengths[s] * direction for s in range(2)], rots, lengths[2] * direction)


def _face(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """Eyes, jaw with a three-joint tongue, upper teeth under the head."""
    head = conv.names["head"]
    for _side, keys, sign in _SIDES:
        _chain(
            tree,
            head,
            [_style(conv, "Eye", keys)],
            [np.array([sign * 0.032, 0.07, 0.075])],
            [_swing(_UP, tree.frames, fps, 0.2, phase=sign)],
            np.array([0.0, 0.0, 0.012]),
        )
    tongue = [_style(conv, f"Tongue{k}") for k in (1, 2, 3)]
    if _chain(
        tree,
        head,
        [_style(conv, "Jaw")],
        [np.array([0.0, -0.02, 0.03])],
        [_swing(np.array([1.0, 0, 0]), tree.frames, fps, 0.1, 0.1)],
        None,
    ):
        _chain(
            tree,
            tree.names[-1],
            tongue,
            [np.array([0.0, -0.01, 0.03]), np.array([0, 0, 0.02]), np.array([0, 0, 0.02])],
            [None, _swing(np.array([1.0, 0, 0]), tree.frames, fps, 0.15), None],
            np.array([0.0, 0.0, 0.015]),
        )
    _chain(tree, head, [_style(conv, "UpperTeeth")], [np.array([0.0, -0.01, 0.07])], [None], None)


def _toes(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """A big toe (two joints) and a small toe under each toe joint, curling."""
    for side, keys, sign in _SIDES:
        toe = conv.names[f"{side}.toe"]
        curl = _swing(np.array([1.0, 0, 0]), tree.frames, fps, 0.2, phase=sign)
        _chain(
            tree,
            toe,
            [_style(conv, "BigToe1", keys), _style(conv, "BigToe2", keys)],
            [np.array([-sign * 0.012, 0.0, 0.02]), np.array([0.0, 0.0, 0.025])],
            [curl, None],
            np.array([0.0, 0.0, 0.015]),
        )
        _chain(
            tree,
            toe,
            [_style(conv, "SmallToe1", keys)],
            [np.array([sign * 0.025, 0.0, 0.0])],
            [curl],
            np.array([0.0, 0.0, 0.015]),
        )


def _breasts(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """A breast under the chest on each side, its translation bouncing a few millimetres."""
    bounce = 0.004 * np.sin(2 * np.pi * np.arange(tree.frames) / fps / 0.7)[:, None] * _UP
    for _side, keys, sign in _SIDES:
        _chain(
            tree,
            conv.names["chest"],
            [_style(conv, "Breast", keys)],
            [np.array([sign * 0.09, -0.06, 0.11]) + bounce],
            [None],
            np.array([0.0, 0.0, 0.04]),
        )


def _twists(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """Roll bones in the chain (at the upper arm, halfway down the calf, no rotation), twist and
    corrective bones as leaves (twisting about the bone, or still)."""
    for side, keys, sign in _SIDES:
        role = {
            r: conv.names[f"{side}.{r}"] for r in ("thigh", "shin", "foot", "upperarm", "forearm", "hand", "collar")
        }
        for word, parent, child, fraction in (
            ("UpperArmRoll", "upperarm", "forearm", 0.0),
            ("CalfRoll", "shin", "foot", 0.5),
        ):
            name = _style(conv, word, keys)
            if name not in tree and tree.parent[tree.index(role[child])] == tree.index(role[parent]):
                tree.insert(name, role[parent], (role[child],), fraction)
        for word, parent, child, fraction in (
            ("WristTwist", "forearm", "hand", 0.85),
            ("ThighRoll", "thigh", "shin", 0.5),
        ):
            bone = tree.bone(role[parent], role[child])
            _chain(
                tree,
                role[parent],
                [_style(conv, word, keys)],
                [fraction * bone],
                [_swing(bone, tree.frames, fps, 0.4, phase=sign)],
                None,
            )
        for word, parent, offset in (
            ("KneeCorrective", "shin", (0.0, 0.0, 0.05)),
            ("ElbowCorrective", "forearm", (0.0, 0.0, -0.04)),
            ("ShoulderCorrective", "collar", (sign * 0.1, 0.03, 0.0)),
        ):
            _chain(tree, role[parent], [_style(conv, word, keys)], [np.array(offset)], [None], None)


def _props(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """A weapon in the right hand: a chain 0.9 m long across the hand."""
    keys = _SIDES[1][1]
    hand = conv.names["right.hand"]
    along = _unit(tree.bone(conv.names["right.forearm"], hand))
    blade = _unit(np.cross(along, _FORWARD if abs(_FORWARD @ along) < 0.9 else _UP))
    words = ("WeaponRoot", "Weapon1", "Weapon2")
    _chain(
        tree,
        hand,
        [_style(conv, w, keys) for w in words],
        [0.06 * along, 0.35 * blade, 0.35 * blade],
        [None] * 3,
        0.2 * blade,
    )


def _ik(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """IK targets at the feet and hands and pole targets at the knees and elbows, under two static
    group joints below the top root: animated translations, each its joint's exact world position."""
    for group, pairs in (
        ("IKFootRoot", (("IKFoot", "foot"), ("PoleKnee", "shin"))),
        ("IKHandRoot", (("IKHand", "hand"), ("PoleElbow", "forearm"))),
    ):
        root = _style(conv, group)
        if root not in tree:
            tree.add(root, top, np.zeros(3))
        for side, keys, _ in _SIDES:
            for word, role in pairs:
                if _style(conv, word, keys) not in tree:
                    tree.follow(_style(conv, word, keys), root, conv.names[f"{side}.{role}"])


def _top(tree: _Tree, conv: Convention, fps: float, top: str) -> None:
    """More top-level children of the root: a centre of mass following the hips, a camera rig."""
    if _style(conv, "CenterOfMass") not in tree:
        tree.follow(_style(conv, "CenterOfMass"), top, conv.names["hips"])
    if _chain(tree, top, [_style(conv, "Camera")], [np.array([0.0, 1.6, 4.0])], [None], None):
        tree.follow(_style(conv, "CameraTarget"), _style(conv, "Camera"), conv.names["head"])


_CLUTTER = {
    "fingers": _fingers,
    "face": _face,
    "toes": _toes,
    "breasts": _breasts,
    "twists": _twists,
    "props": _props,
    "ik": _ik,
    "top": _top,
}


def _rename(tree: _Tree, roles: dict[str, str], conv: Convention) -> dict[str, str]:
    """Every joint of the take renamed by its role (End Sites ``<parent>_end`` follow their parent);
    returns original name -> new name."""
    template, finger_words, segments = conv.fingers
    keys = {side: k for side, k, _ in _SIDES}

    def name_of(role: str) -> str:
        side, _, bare = role.rpartition(".")
        finger = re.fullmatch(r"([a-z]+)(\d)", bare)
        if finger and finger[1] in FINGERS:
            return template.format(
                **keys[side], Finger=finger_words[FINGERS.index(finger[1])], Seg=segments[int(finger[2]) - 1]
            )
        return conv.names[role]

    renamed = {}
    for j, old in enumerate(tree.names):
        if old in roles:
            renamed[old] = name_of(roles[old])
        elif old.endswith("_end") and not tree.children(j) and tree.parent[j] >= 0:
            renamed[old] = f"{renamed[tree.names[tree.parent[j]]]}_end"
        else:
            raise InputError(f"zoo: the take's joint {old!r} has no role in zoo_conventions.TAKE_ROLES")
    if len(set(renamed.values())) != len(renamed):
        raise ValueError(f"zoo: {conv.key} names two joints of the take alike")
    tree.names = [renamed[n] for n in tree.names]
    return renamed


def _rest_frames(
    rig: RigMotion, rest: str, conv: Convention, placeholder: str | None, rng: np.random.Generator
) -> np.ndarray:
    """(J, 3, 3) the constant frame change Q_j of each joint (see the module docstring): "original"
    W^T (the take's rest turned into the rig's world, what W alone does), "apose" A W^T on the arms
    (A turning each arm's rest 45 degrees below horizontal), "local_x" a frame whose x is along the
    joint's longest child offset (rolled at random; a random frame where the children have no
    length); an End Site takes its parent's, the placeholder root W^T (the identity in the rig's world)."""
    sk = rig.skeleton
    w_t = world_matrix(conv.up).T
    q = np.tile(w_t, (sk.num_joints, 1, 1))
    if rest == "apose":
        rest_m = sk.rest_positions_m()
        for side, _, sign in _SIDES:
            arm = sk.index(conv.names[f"{side}.upperarm"])
            bone = _unit(rest_m[sk.index(conv.names[f"{side}.forearm"])] - rest_m[arm])
            a = np.radians(_A_POSE_DEG)
            turn = shortest_arc(np.array([sign * np.cos(a), -np.sin(a), 0.0]), bone)  # Q^T bone: 45 degrees down
            below = {arm}
            for j in range(arm, sk.num_joints):
                if sk.parents[j] in below:
                    below.add(j)
            q[sorted(below)] = turn @ w_t
    elif rest == "local_x":
        for j in range(sk.num_joints):
            kids = sk.children(j)
            if not kids and sk.joint_names[j].endswith("_end"):
                q[j] = q[sk.parents[j]]
                continue
            lengths = [np.linalg.norm(sk.offsets_m[c]) for c in kids]
            if kids and max(lengths) > 1e-6:
                x = sk.offsets_m[kids[int(np.argmax(lengths))]] / max(lengths)
                r = rng.normal(size=3)
                y = _unit(r - (r @ x) * x)
                q[j] = np.stack([x, y, np.cross(x, y)], axis=1)
            else:
                q[j] = Rotation.random(random_state=rng).as_matrix()
    if placeholder is not None:
        q[sk.index(placeholder)] = w_t
    return q


def _reframe(rig: RigMotion, q: np.ndarray, w: np.ndarray, up: str) -> RigMotion:
    """The same motion with joint frames changed by Q (J, 3, 3) and the world by W (3, 3)."""
    parents = rig.skeleton.parents
    q_t = torch.as_tensor(q)
    q_parent = torch.as_tensor(np.stack([q[p] if p >= 0 else w.T for p in parents]))  # the root's "parent frame" is W^T
    local = q_parent.transpose(-1, -2) @ rig.local_rotmats @ q_t
    per_frame = (
        rig.joint_offsets_m
        if rig.joint_offsets_m is not None
        else torch.as_tensor(rig.skeleton.offsets_m).expand(rig.num_frames, -1, -1)
    )
    offsets = (q_parent.transpose(-1, -2) @ per_frame[..., None])[..., 0]
    sk = rig.skeleton
    skeleton = Skeleton(sk.name, sk.joint_names, sk.parents, offsets.mean(0).numpy(), dict(sk.meta))
    root = rig.root_position_m @ torch.as_tensor(w).T
    return RigMotion(
        skeleton,
        local,
        root,
        rig.fps,
        up,
        rig.source,
        dict(rig.meta),
        joint_offsets_m=offsets if rig.joint_offsets_m is not None else None,
    )


def _tool_joints(tree: _Tree, conv: Convention, fps: float) -> list[str]:
    """The convention's own joints the take lacks (``Convention.inserts``, ``leaves``, ``follows``);
    returns notes saying which."""
    inserted = [
        tree.insert(name, parent, children, fraction)
        for name, parent, children, fraction in conv.inserts
        if name not in tree
        and parent in tree
        and all(c in tree and tree.parent[tree.index(c)] == tree.index(parent) for c in children)
    ]
    leaves = 0
    for name, parent, child, fraction, offset in conv.leaves:
        if name in tree or parent not in tree or (child and child not in tree):
            continue
        bone = tree.bone(parent, child) if child else np.zeros(3)
        rot = (
            _swing(bone, tree.frames, fps, 0.3 * fraction) if child else None
        )  # a twist bone turns with its share of the twist
        tree.add(name, parent, fraction * bone + np.asarray(offset), rot)
        leaves += 1
    follows = []
    for name, parent, target in conv.follows:
        if name not in tree and parent in tree:
            follows.append(tree.follow(name, parent, target) if target else tree.add(name, parent, np.zeros(3)))
    notes = [f"in the chain, no rotation: {', '.join(inserted)}"] if inserted else []
    notes += [f"{leaves} twist / share leaves"] if leaves else []
    return notes + ([f"IK / helper chains: {', '.join(follows)}"] if follows else [])


def build_rig(spec: ZooSpec, original: RigMotion, first_frame: int = 0) -> ZooRig:
    """One zoo rig from its original take (already cut to the frames wanted, ``first_frame`` its
    first frame in the take)."""
    conv = spec.convention
    if original.up_axis != "y":
        raise InputError(f"zoo: takes are Y up, {spec.take} is {original.up_axis!r} up")
    tree = _Tree(original)
    renamed = _rename(tree, TAKE_ROLES[spec.take], conv)
    notes = [f"{conv.tool} naming and hierarchy"]
    placeholder = conv.placeholder if spec.messy or conv.placeholder_clean else None
    if placeholder is not None:
        tree.add_root(placeholder)
        notes.append(f"static root {placeholder}, the root motion in {conv.names['hips']}'s translation")
    notes += _tool_joints(tree, conv, original.fps)
    clutter = CLUTTER if spec.messy else conv.clutter
    top = tree.names[tree.parent.index(-1)]
    before = len(tree.names)
    for kind in clutter:
        _CLUTTER[kind](tree, conv, original.fps, top)
    if clutter:
        notes.append(f"clutter: {', '.join(clutter)} ({len(tree.names) - before} joints)")
    rest = "local_x" if spec.messy else conv.rest
    notes.append(
        {
            "original": "the take's rest pose",
            "apose": "A-pose rest (arms 45 deg down)",
            "local_x": "rest offsets along each joint's local +x, the pose in the channels",
        }[rest]
    )
    rig = tree.to_rig(spec.name, original.fps)
    rng = np.random.default_rng(zlib.crc32(spec.name.encode()))
    rig = _reframe(rig, _rest_frames(rig, rest, conv, placeholder, rng), world_matrix(conv.up), conv.up)
    unit = _unit_name(spec.unit_m)
    channels = "all" if spec.messy else conv.channels
    notes.append(
        f"{conv.up.upper()} up, {unit}, {conv.euler}{' (per joint)' if conv.euler_roles else ''}"
        f"{', six channels on every joint' if channels == 'all' else ''}"
    )
    by_role = {
        name: conv.euler_roles[role.rpartition(".")[2]]
        for role, name in conv.names.items()
        if role.rpartition(".")[2] in conv.euler_roles
    }
    orders = {n: by_role.get(n, conv.euler) for n in rig.skeleton.joint_names}
    expected = {k: renamed[v] for k, v in resolve_map(original, None).joints.items()}
    return ZooRig(
        spec.name,
        conv.key,
        spec.take,
        first_frame,
        rig,
        spec.unit_m,
        conv.up,
        expected,
        "; ".join(notes),
        renamed,
        orders,
        channels,
    )


def build_zoo(shared_data: str | Path, frames: slice | None = None) -> list[ZooRig]:
    """Every zoo rig (``zoo_specs``) from the takes under ``shared_data`` (../shared/data), each cut
    to ``frames`` (a slice of its take, for fast tests; default all)."""
    frames = slice(None) if frames is None else frames
    if frames.step not in (None, 1):
        raise InputError(f"zoo frames must be a contiguous slice, got step {frames.step}")
    originals: dict[str, tuple[RigMotion, int]] = {}
    zoo = []
    for spec in zoo_specs():
        if spec.take not in originals:
            full = original_take(shared_data, spec.take)
            start, stop, _ = frames.indices(full.num_frames)
            originals[spec.take] = (full.slice(start, stop), start)
        zoo.append(build_rig(spec, *originals[spec.take]))
    return zoo


def _length_decimals(unit_m: float) -> int:
    """Decimals of lengths in the file unit for 1e-8 m steps, so files are exact to well under 1e-6 m."""
    return max(0, int(np.ceil(8 + np.log10(unit_m))))


def write_zoo(out_dir: str | Path, zoo: list[ZooRig]) -> list[Path]:
    """Each zoo rig as ``<name>.bvh`` in its unit, up axis, rotation orders and channels, plus
    ``zoo.json`` (per rig: name, convention, take, frames, unit, unit_m, up, expected_map, notes,
    file). Returns the paths written (the manifest last)."""
    out = Path(out_dir)
    paths, manifest = [], []
    for z in zoo:
        path = write_bvh(
            out / f"{z.name}.bvh",
            z.rig,
            z.unit_m,
            rotation_order=z.rotation_order,
            position_channels=z.position_channels,
            length_decimals=_length_decimals(z.unit_m),
        )
        paths.append(path)
        manifest.append(
            {
                "name": z.name,
                "convention": z.convention,
                "take": z.take,
                "frames": [z.first_frame, z.first_frame + z.rig.num_frames],
                "unit": z.unit,
                "unit_m": z.unit_m,
                "up": z.up,
                "expected_map": z.expected_map,
                "notes": z.notes,
                "file": path.name,
            }
        )
    atomic_write_text(out / "zoo.json", json.dumps(manifest, indent=1) + "\n")
    return [*paths, out / "zoo.json"]


def position_error_m(zoo: ZooRig, original: RigMotion, rig: RigMotion | None = None) -> float:
    """Largest distance (m) over frames and the original's joints between the original's world
    joint positions and the zoo rig's (``rig``: a reading of its file, in metres; default the zoo's
    own), its world axes turned back."""
    rig = zoo.rig if rig is None else rig
    if rig.num_frames != original.num_frames:
        raise ValueError(f"zoo rig {zoo.name} has {rig.num_frames} frames, the original {original.num_frames}")
    _, x = rig.forward()
    _, x0 = original.forward()
    idx = [rig.skeleton.index(zoo.renamed[n]) for n in original.skeleton.joint_names]
    back = x[:, idx] @ torch.as_tensor(world_matrix(zoo.up), dtype=x.dtype)  # W^T x, row vectors
    return float((back - x0.to(x.dtype)).norm(dim=-1).max())
