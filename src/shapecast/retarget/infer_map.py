"""A joint map for a rig that no shipped map fits, inferred from its topology, bone lengths, names
and motion: any humanoid hierarchy whatever its naming convention (Mixamo ``mixamorig:LeftUpLeg``,
HumanIK ``LeftUpLeg``, Character Creator ``CC_Base_L_Thigh``, Unreal ``thigh_l``, Xsens
``RightUpperLeg``, Daz ``lThighBend``, Rigify ``DEF-thigh.L``, VRoid ``J_Bip_L_UpperLeg``, VRM
``leftUpperLeg``, the CMU rigs, SMPL's own names) and whatever its rest pose.

Nothing here reads the rest pose's directions: production rigs export zero rotations that are not
a standing body (offsets along each joint's local +x, the orientation in the channels). Lengths
are bone lengths (the offsets' norms, the same in every pose); directions come from the motion's
joint positions (a rig given without motion falls back to its rest pose).

1. Not body, by name: IK and pole targets, props and weapons, spring bones (VRoid's ``J_Sec_*``,
   hair, skirts, tails, cloth), breasts, the face (eyes, jaw, tongue, teeth, brows, lips), and what
   hangs below them.
2. Whole-body hypotheses, scored: a chest (a joint with three or more kept child branches: two arms
   and the head), a pelvis above it, and two legs below the pelvis on another branch (their own
   fork may sit below the pelvis, as Character Creator's ``CC_Base_Pelvis`` below ``CC_Base_Hip``).
   Each branch is followed to its farthest leaf. A hypothesis is scored by left/right symmetry of
   the legs and of the arms, the proportions of legs, arms, head and trunk to the body's height,
   the names along each chain (leg words on the legs, arm words on the arms, head or neck on the
   head, no word of another limb), the sides the names give, and enough joints on each limb. The
   best one is kept; ``JointMap.extra["why"]`` gives its figures and the runner-up's.
3. Up from the motion: the median feet -> head direction, snapped to the nearest signed axis
   (refused if the body stands more than 30 degrees off every axis).
4. Joints along each limb by bone lengths: joints at one place (zero-length bones) count once and
   each role takes the deepest of them (its global rotation holds all their turns, as the shipped
   CMU maps do). Twist, roll, share and corrective bones are skipped. Legs: the two longest
   consecutive segments are thigh and shin (hip, knee, ankle), the next joint is SMPL's foot. Arms:
   the wrist is the first place from which the rest of the chain (hand and fingers) is shorter than
   15 % of the body's height; elbow and shoulder are the places before it; the collar is the first
   place between the chest and the shoulder; SMPL's hand is the wrist's child of the middle finger
   (by name), else the child pointing furthest along the forearm. Spine: the joints between pelvis
   and chest (two: spine1, spine2; one: spine1; more: those nearest SMPL's spine1 and spine2 by
   length along the chain). Head: the first joint of the head chain named ``head``, else the
   chain's first fork, else its end's parent; the neck is the head's parent.
5. Left and right from the names (``Left``/``L``/``l``/``_l``/``.L`` in any of the conventions
   above); where the names do not tell, from the motion: left = up x forward, forward the way the
   toes point. Refused where neither tells.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations

import numpy as np

from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.joint_map import JointMap

__all__ = ["infer_map", "name_tokens", "name_side"]

_TOKEN = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
# Bones beside or within a limb that SMPL has no joint for: twist / roll / share / corrective bones,
# and Daz's metatarsals between the ankle and the toes (SMPL's foot joint is the ball of the foot).
_HELPER_WORDS = {"twist", "roll", "share", "corrective", "metatarsal", "metatarsals"}
# Subtrees that are not the body, by a word of their top joint's name.
_NOT_BODY = {
    "ik",
    "pole",
    "target",
    "goal",
    "effector",
    "prop",
    "props",
    "weapon",
    "sword",
    "gun",
    "shield",
    "attach",
    "socket",
    "grip",
    "camera",
    "sec",
    "hair",
    "skirt",
    "tail",
    "cloth",
    "cape",
    "breast",
    "bust",
    "eye",
    "eyes",
    "eyelid",
    "jaw",
    "tongue",
    "teeth",
    "tooth",
    "brow",
    "lip",
    "lips",
    "cheek",
    "nose",
    "ear",
    "facial",
    "face",
    "mouth",
    "chin",
}
_NOT_HEAD = {"top", "end", "nub", "tip", "site"}
_MIDDLE = {"middle", "mid", "third"}  # Xsens counts the fingers: First (thumb) .. Fifth
# Body words that a lower-case side letter may stand before, glued: CMU's lfemur, rhand, Daz's lThighBend.
_BODY_WORDS = (
    "hip",
    "thigh",
    "femur",
    "upleg",
    "knee",
    "shin",
    "tibia",
    "calf",
    "leg",
    "ankle",
    "foot",
    "toe",
    "ball",
    "buttock",
    "collar",
    "clavicle",
    "shoulder",
    "shldr",
    "humerus",
    "arm",
    "elbow",
    "forearm",
    "radius",
    "wrist",
    "hand",
    "finger",
    "thumb",
    "index",
    "mid",
    "ring",
    "pinky",
    "eye",
    "big",
    "metatarsal",
)
_LEG_WORDS = {
    "hip",
    "thigh",
    "femur",
    "upleg",
    "leg",
    "knee",
    "shin",
    "tibia",
    "calf",
    "ankle",
    "foot",
    "toe",
    "toes",
    "ball",
    "buttock",
    "metatarsals",
}
_HAND_WORDS = {"hand", "finger", "fingers", "thumb", "index", "middle", "mid", "ring", "pinky", "little"}
_ARM_WORDS = {
    "collar",
    "clavicle",
    "shoulder",
    "shldr",
    "humerus",
    "arm",
    "upperarm",
    "forearm",
    "lowerarm",
    "elbow",
    "radius",
    "wrist",
    *_HAND_WORDS,
}
# Hands, fingers and toes are chains of numbered segments, not split bones (Biped's Finger2 > Finger21).
_DIGIT_WORDS = _HAND_WORDS | {"toe", "toes"}
_HEAD_WORDS = {"head", "neck", "skull"}
_WRIST_REACH = 0.15  # the hand and fingers beyond the wrist: shorter than this fraction of the height
_SAME_PLACE_M = 1e-3  # a bone shorter than this joins two joints at one place
_MAX_TILT_DEG = 30.0
# The body's proportions (fraction of its height: feet to the head chain's end), generous ranges.
_PROPORTIONS = {"leg": (0.38, 0.62), "arm": (0.22, 0.6), "head": (0.03, 0.35), "trunk": (0.12, 0.45)}
_MOTION_FRAMES = 32
_WANDER_BONES = 4.0  # an offset moving more than this many median bone lengths carries no bone


def name_tokens(name: str) -> list[str]:
    """The lower-case words of a joint name: namespaces (``mixamorig:``, ``Armature|``) dropped,
    split at separators, case changes and digits (``CC_Base_L_Thigh`` -> cc, base, l, thigh)."""
    name = re.split(r"[:|]", name)[-1]
    return [t.lower() for t in _TOKEN.findall(re.sub(r"[^A-Za-z0-9]+", " ", name))]


def name_side(name: str) -> str | None:
    """``left``, ``right`` or None, by the name's words (``Left``, ``L``, ``_l``, ``.L``, CMU's ``lfemur``)."""
    sides = set()
    for t in name_tokens(name):
        if t in ("l", "left"):
            sides.add("left")
        elif t in ("r", "right"):
            sides.add("right")
        elif len(t) > 3 and t[0] in "lr" and t[1:].startswith(_BODY_WORDS):
            sides.add("left" if t[0] == "l" else "right")
    return sides.pop() if len(sides) == 1 else None


@lru_cache(maxsize=1)
def _smpl_spine_fractions() -> tuple[float, float]:
    """Positions of SMPL's spine1 and spine2 along the chain pelvis (0) -> spine3 (1), mean shape."""
    from shapecast.body.smpl import smpl_skeleton

    bone = np.linalg.norm(smpl_skeleton().offsets_m, axis=1)
    along = np.cumsum([0.0, bone[3], bone[6], bone[9]])
    return float(along[1] / along[3]), float(along[2] / along[3])


def _finger_number(tokens: list[str]) -> int | None:
    """The n of a name ``Finger<n>...`` (Rokoko's ``LeftFinger3``, Biped's ``Bip001 L Finger21``: 2), else None."""
    return next((int(b[0]) for a, b in zip(tokens, tokens[1:]) if a == "finger" and b.isdigit()), None)


class _Rig:
    """A skeleton's tree without the subtrees that are not the body, its bone lengths, and joint
    positions from its motion (up to ``_MOTION_FRAMES`` frames, rig axes; the rest pose without).
    ``wandering``: joints whose offset the motion moves by more than a few bones' length (root motion
    on a placeholder's child, targets, a centre of mass): no bone, their offset's mean is no length."""

    def __init__(self, skeleton: Skeleton, positions_m: np.ndarray, path, wandering: frozenset[int] = frozenset()):
        self.sk, self.path, self.pos = skeleton, path, positions_m  # pos: (F, J, 3)
        self.names = skeleton.joint_names
        self.parents = skeleton.parents
        self.tokens = [name_tokens(n) for n in self.names]
        self.first_finger = 0 if any(_finger_number(t) == 0 for t in self.tokens) else 1
        n = skeleton.num_joints
        self.kept = [True] * n
        for j, p in enumerate(self.parents):  # parents come first: a kept flag is final when read
            self.kept[j] = not _NOT_BODY & set(self.tokens[j]) and (p < 0 or self.kept[p])
        self.kids: list[list[int]] = [[] for _ in range(n)]
        for j, p in enumerate(self.parents):
            if p >= 0 and self.kept[j]:
                self.kids[p].append(j)
        self.bone = np.linalg.norm(skeleton.offsets_m, axis=1)
        self.bone[[j for j, p in enumerate(self.parents) if p < 0 or j in wandering]] = 0.0
        self.along = np.zeros(n)  # path length from the root
        for j, p in enumerate(self.parents):
            if p >= 0:
                self.along[j] = self.along[p] + self.bone[j]
        self.reach = np.zeros(n)  # longest path length below each joint
        self.far = list(range(n))  # the leaf at its end
        for j in reversed(range(n)):
            for c in self.kids[j]:
                if self.bone[c] + self.reach[c] > self.reach[j]:
                    self.reach[j], self.far[j] = self.bone[c] + self.reach[c], self.far[c]

    def refuse(self, why: str) -> InputError:
        return InputError(
            f"cannot infer a joint map for this {self.sk.num_joints}-joint rig ({', '.join(self.names[:5])}, ...): "
            f"{why}; pass one with --map map.yaml",
            self.path,
        )

    def chain(self, top: int, j: int) -> list[int]:
        """Joints from below ``top`` down to ``j`` (inclusive), top first."""
        out = []
        while j != top:
            out.append(j)
            j = self.parents[j]
        return out[::-1]

    def length(self, top: int, j: int) -> float:
        """Path length from ``top`` down to its descendant ``j``."""
        return float(self.along[j] - self.along[top])

    def ancestors(self, j: int) -> list[int]:
        out = []
        while self.parents[j] >= 0:
            j = self.parents[j]
            out.append(j)
        return out

    def helper(self, j: int) -> bool:
        """A twist, roll, share, corrective or metatarsal bone, or the second half of a split limb bone
        (Rigify's ``DEF-thigh.L.001`` below ``DEF-thigh.L``: its name is its parent's and a number)."""
        if any(t in _HELPER_WORDS for t in self.tokens[j]):
            return True
        p = self.parents[j]
        words = [t for t in self.tokens[j] if not t.isdigit()]
        same = p >= 0 and len(words) < len(self.tokens[j]) and words == [t for t in self.tokens[p] if not t.isdigit()]
        return same and bool(set(words) & (_LEG_WORDS | _ARM_WORDS) - _DIGIT_WORDS)

    def middle_finger(self, j: int) -> bool:
        """Named as the middle finger: ``Middle``, ``Mid``, Xsens's ``Third``, or the third of numbered
        fingers: ``Finger3`` (Rokoko counts from 1) or ``Finger2`` in a rig with a ``Finger0`` (3ds
        Max Biped counts from 0)."""
        if _MIDDLE & set(self.tokens[j]):
            return True
        n = _finger_number(self.tokens[j])
        return n is not None and n == self.first_finger + 2

    def places(self, chain: list[int], skip_helpers: bool) -> list[tuple[float, list[int]]]:
        """``chain`` (below some top joint) grouped into places: [(length along the chain from the
        top, joints there in chain order)], the first the top's place (with the chain's joints on it).
        A skipped helper's bone still counts in the length."""
        out: list[tuple[float, list[int]]] = [(0.0, [])]
        along = 0.0
        for j in chain:
            along += self.bone[j]
            if skip_helpers and self.helper(j):
                continue
            if along - out[-1][0] <= _SAME_PLACE_M:
                out[-1][1].append(j)
            else:
                out.append((along, [j]))
        return out

    def median_direction(self, a: int, b: int) -> np.ndarray:
        """(3,) the unit direction a -> b, median over the motion's frames."""
        d = self.pos[:, b] - self.pos[:, a]
        d = np.median(d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12), axis=0)
        return d / max(float(np.linalg.norm(d)), 1e-12)


def _words(rig: _Rig, chain: list[int]) -> set[str]:
    return {t for j in chain for t in rig.tokens[j]}


def _side_by_names(rig: _Rig, chain: list[int]) -> str | None:
    votes = [s for s in (name_side(rig.names[j]) for j in chain) if s]
    if votes and votes.count(votes[0]) == len(votes):
        return votes[0]
    return None


@dataclass
class _Hypothesis:
    """A whole body: pelvis, chest, the legs' fork, the five limb ends, and its score (lower is better)."""

    pelvis: int
    chest: int
    fork: int
    legs: tuple[int, int]
    arms: tuple[int, int]
    head: int
    score: float
    figures: dict

    def describe(self, rig: _Rig) -> str:
        f = self.figures
        return (
            f"pelvis {rig.names[self.pelvis]}, chest {rig.names[self.chest]}: legs "
            f"{f['leg'][0]:.2f}/{f['leg'][1]:.2f} m, arms {f['arm'][0]:.2f}/{f['arm'][1]:.2f} m, head {f['head']:.2f} "
            f"m, trunk {f['trunk']:.2f} m, score {self.score:.2f}"
        )


def _outside(x: float, lo: float, hi: float) -> float:
    return max(lo - x, 0.0, x - hi) / (hi - lo)


def _score(
    rig: _Rig, pelvis: int, chest: int, fork: int, legs: tuple[int, int], arms: tuple[int, int], head: int
) -> _Hypothesis:
    leg = tuple(rig.length(pelvis, e) for e in legs)
    arm = tuple(rig.length(chest, e) for e in arms)
    head_len, trunk = rig.length(chest, head), rig.length(pelvis, chest)
    height = max(float(np.mean(leg)) + trunk + head_len, 1e-9)
    score = 10 * abs(leg[0] - leg[1]) / max(leg) + 10 * abs(arm[0] - arm[1]) / max(arm)
    for what, x in (("leg", float(np.mean(leg))), ("arm", float(np.mean(arm))), ("head", head_len), ("trunk", trunk)):
        score += 5 * _outside(x / height, *_PROPORTIONS[what])
    if head_len > min(arm):
        score += 2
    chains = {
        "leg": [rig.chain(pelvis, e) for e in legs],
        "arm": [rig.chain(chest, e) for e in arms],
        "head": [rig.chain(chest, head)],
    }
    own = {"leg": _LEG_WORDS, "arm": _ARM_WORDS, "head": _HEAD_WORDS}
    for what, cs in chains.items():
        for c in cs:
            words = _words(rig, c)
            score -= 0.5 * bool(words & own[what])
            score += 3 * bool(words & set().union(*(own[o] for o in own if o != what)) - own[what])
    for what in ("leg", "arm"):
        sides = [_side_by_names(rig, c) for c in chains[what]]
        if None not in sides:
            score += -1 if sides[0] != sides[1] else 3
    # Enough places on each limb: pelvis, hip, knee, ankle; chest, shoulder, elbow, wrist.
    for c in chains["leg"] + chains["arm"]:
        if len(rig.places(c, skip_helpers=True)) < 4:
            score += 5
    figures = {"leg": leg, "arm": arm, "head": head_len, "trunk": trunk, "height": height}
    return _Hypothesis(pelvis, chest, fork, legs, arms, head, score, figures)


def _hypotheses(rig: _Rig) -> list[_Hypothesis]:
    """Every whole-body reading of the tree (see the module docstring) whose legs and arms are long
    enough against its own height to be limbs, scored."""
    out = []
    for chest in range(len(rig.names)):
        if not rig.kept[chest] or len(rig.kids[chest]) < 3:
            continue
        ends = [rig.far[c] for c in rig.kids[chest]]
        for trio in combinations(ends, 3):
            for head in trio:
                arms = tuple(e for e in trio if e != head)
                arm, head_len = min(rig.length(chest, e) for e in arms), rig.length(chest, head)
                for pelvis in rig.ancestors(chest):
                    spine_child = next(c for c in rig.kids[pelvis] if c == chest or c in rig.ancestors(chest))
                    trunk = rig.length(pelvis, chest)
                    for fork in _leg_forks(rig, pelvis, spine_child):
                        legs = [rig.far[c] for c in rig.kids[fork] if c != spine_child]
                        for pair in combinations(legs, 2):
                            leg = min(rig.length(pelvis, e) for e in pair)
                            height = leg + trunk + head_len
                            if leg >= 0.25 * height and arm >= 0.15 * height:
                                out.append(_score(rig, pelvis, chest, fork, pair, arms, head))
    return out


def _leg_forks(rig: _Rig, pelvis: int, spine_child: int) -> list[int]:
    """The joints where two legs may branch: the pelvis itself, or a joint below it on a branch
    other than the spine's, reached through single-child joints (Character Creator's Pelvis)."""
    forks = [pelvis]
    for c in rig.kids[pelvis]:
        if c == spine_child:
            continue
        j = c
        while len(rig.kids[j]) == 1:
            j = rig.kids[j][0]
        if len(rig.kids[j]) >= 2:
            forks.append(j)
    return forks


def _leg(rig: _Rig, pelvis: int, end: int) -> dict[str, int]:
    places = rig.places(rig.chain(pelvis, end), skip_helpers=True)
    if len(places) < 4:
        raise rig.refuse(f"the leg ending at {rig.names[end]!r} has fewer than three joints below the pelvis")
    seg = [places[i][0] - places[i - 1][0] for i in range(1, len(places))]
    k = max(range(1, len(seg)), key=lambda i: seg[i - 1] + seg[i])  # places k-1 -> k -> k+1: thigh, shin
    hip, knee, ankle = places[k - 1][1], places[k][1], places[k + 1][1]
    if not hip:
        raise rig.refuse(f"the leg ending at {rig.names[end]!r} has no hip joint apart from the pelvis")
    out = {"hip": hip[-1], "knee": knee[-1], "ankle": ankle[-1]}
    if k + 2 < len(places):
        out["foot"] = places[k + 2][1][-1]
    return out


def _arm(rig: _Rig, chest: int, end: int, height: float) -> dict[str, int]:
    places = rig.places(rig.chain(chest, end), skip_helpers=True)
    total = places[-1][0]
    w = next((i for i in range(2, len(places)) if total - places[i][0] <= _WRIST_REACH * height), None)
    if w is None or not places[w - 2][1]:
        raise rig.refuse(f"the arm ending at {rig.names[end]!r} has no shoulder, elbow and wrist")
    out = {"shoulder": places[w - 2][1][-1], "elbow": places[w - 1][1][-1], "wrist": places[w][1][-1]}
    collar = next((p[1][-1] for p in places[: w - 2] if p[1]), None)
    if collar is not None:
        out["collar"] = collar
    wrist = out["wrist"]
    fingers = [c for c in rig.kids[wrist] if not rig.helper(c)]
    middle = [c for c in fingers if rig.middle_finger(c)]
    if middle:
        out["hand"] = middle[0]
    elif fingers:
        forearm = rig.median_direction(out["elbow"], wrist)
        out["hand"] = max(
            fingers,
            key=lambda c: (
                float(rig.median_direction(wrist, rig.far[c]) @ forearm) if rig.reach[c] + rig.bone[c] > 0 else -2.0
            ),
        )
    return out


def _spine(rig: _Rig, pelvis: int, chest: int) -> dict[str, int]:
    between = rig.chain(pelvis, chest)[:-1]
    if len(between) <= 2:
        return dict(zip(("spine1", "spine2"), between))
    total = max(rig.length(pelvis, chest), 1e-9)
    h = [rig.length(pelvis, j) / total for j in between]
    f1, f2 = _smpl_spine_fractions()
    i1 = min(range(len(between) - 1), key=lambda i: abs(h[i] - f1))
    i2 = min(range(i1 + 1, len(between)), key=lambda i: abs(h[i] - f2))
    return {"spine1": between[i1], "spine2": between[i2]}


def _head(rig: _Rig, chest: int, end: int) -> dict[str, int]:
    chain = rig.chain(chest, end)
    named = [j for j in chain if "head" in rig.tokens[j] and not _NOT_HEAD & set(rig.tokens[j])]
    if named:
        head = named[0]
    else:
        forks = [j for j in chain if len(rig.kids[j]) > 1]
        head = forks[0] if forks else (rig.parents[end] if rig.names[end].endswith("_end") and len(chain) > 1 else end)
    out = {"head": head}
    if rig.parents[head] != chest:
        out["neck"] = rig.parents[head]
    return out


def _assign_sides(
    rig: _Rig, chains: list[list[int]], anchors: list[int], left_dir: np.ndarray | None, what: str
) -> tuple[int, int]:
    """Indices (left, right) into ``chains`` (two limbs), by names, else by ``anchors`` along ``left_dir``."""
    by_name = [_side_by_names(rig, c) for c in chains]
    if sorted(s or "" for s in by_name) == ["left", "right"]:
        return (0, 1) if by_name[0] == "left" else (1, 0)
    if left_dir is None:
        raise rig.refuse(f"cannot tell the left {what} from the right: the names do not say and no toes point forward")
    lateral = np.median((rig.pos[:, anchors[0]] - rig.pos[:, anchors[1]]) @ left_dir)
    return (0, 1) if lateral > 0 else (1, 0)


def _positions(rig_or_skeleton) -> tuple[Skeleton, np.ndarray, frozenset[int]]:
    """The skeleton, (F, J, 3) joint positions (up to ``_MOTION_FRAMES`` frames of a rig motion
    spread over the clip, or the rest pose of a bare skeleton) and the wandering joints (``_Rig``)."""
    if isinstance(rig_or_skeleton, Skeleton):
        return rig_or_skeleton, rig_or_skeleton.rest_positions_m()[None], frozenset()
    rig = rig_or_skeleton
    t = np.unique(np.linspace(0, rig.num_frames - 1, _MOTION_FRAMES).round().astype(int))
    offsets = rig.joint_offsets_m
    wandering = frozenset()
    if offsets is not None:
        spread = (offsets - offsets.mean(0)).norm(dim=-1).amax(0).numpy()
        bones = np.linalg.norm(rig.skeleton.offsets_m, axis=1)
        wandering = frozenset(int(j) for j in np.nonzero(spread > _WANDER_BONES * np.median(bones[bones > 0]))[0])
        offsets = offsets[t]
    _, pos = rig.skeleton.forward(rig.local_rotmats[t], rig.root_position_m[t], offsets)
    return rig.skeleton, pos.numpy(), wandering


def infer_map(rig, path: str | None = None) -> JointMap:
    """The joint map of a humanoid ``rig`` (a ``RigMotion``, or a bare ``Skeleton`` read in its rest
    pose), see the module docstring; InputError where it cannot decide, saying why."""
    skeleton, positions, wandering = _positions(rig)
    path = path if path is not None else (None if isinstance(rig, Skeleton) else rig.source or None)
    r = _Rig(skeleton, positions, path, wandering)
    found = sorted(_hypotheses(r), key=lambda h: h.score)
    if not found:
        shown = ", ".join(repr(r.names[j]) for j in range(len(r.names)) if len(r.kids[j]) >= 2)
        raise r.refuse(
            "no joint has the three branches of a chest (two arms and a head) above two legs (branching joints: "
            f"{shown or 'none'})"
        )
    best = found[0]
    if best.score > 6:
        raise r.refuse(f"no reading of its tree looks like a body (best: {best.describe(r)})")
    pelvis, chest, height = best.pelvis, best.chest, best.figures["height"]

    feet = positions[:, list(best.legs)].mean(axis=1)
    up_vec = np.median(positions[:, best.head] - feet, axis=0)
    norm = float(np.linalg.norm(up_vec))
    if norm <= 0:
        raise r.refuse("its head end and feet coincide")
    axis = int(np.argmax(np.abs(up_vec)))
    if abs(up_vec[axis]) < np.cos(np.radians(_MAX_TILT_DEG)) * norm:
        raise r.refuse(
            f"it stands more than {_MAX_TILT_DEG:g} degrees off every axis (feet -> head {np.round(up_vec / norm, 2)})"
        )
    up = np.zeros(3)
    up[axis] = np.sign(up_vec[axis])
    up_name = ("-" if up_vec[axis] < 0 else "") + "xyz"[axis]

    leg = [_leg(r, pelvis, e) for e in best.legs]
    arm = [_arm(r, chest, e, height) for e in best.arms]
    toes = np.stack([positions[:, e] - positions[:, lg["ankle"]] for e, lg in zip(best.legs, leg)]).mean(
        axis=0
    )  # (F, 3)
    forward = np.median(toes - (toes @ up)[:, None] * up, axis=0)
    left_dir = np.cross(up, forward / np.linalg.norm(forward)) if np.linalg.norm(forward) > 0.02 * height else None
    hips = np.linalg.norm(positions[:, leg[0]["hip"]] - positions[:, leg[1]["hip"]], axis=1)
    if np.median(hips) < 0.005 * height:
        raise r.refuse(f"its two hips ({r.names[leg[0]['hip']]!r}, {r.names[leg[1]['hip']]!r}) are at one place")
    li, ri = _assign_sides(r, [r.chain(pelvis, e) for e in best.legs], [lg["hip"] for lg in leg], left_dir, "leg")
    la, ra = _assign_sides(r, [r.chain(chest, e) for e in best.arms], [a["shoulder"] for a in arm], left_dir, "arm")

    joints: dict[str, int] = {
        "pelvis": pelvis,
        "spine3": chest,
        **_spine(r, pelvis, chest),
        **_head(r, chest, best.head),
    }
    for side, i in (("left", li), ("right", ri)):
        joints.update({f"{side}_{role}": j for role, j in leg[i].items()})
    for side, i in (("left", la), ("right", ra)):
        joints.update({f"{side}_{role}": j for role, j in arm[i].items()})
    runner_up = next((h for h in found[1:] if (h.pelvis, h.chest) != (best.pelvis, best.chest)), None)
    why = best.describe(r) + (f"; next best: {runner_up.describe(r)}" if runner_up is not None else "")
    return JointMap(
        name=f"{skeleton.name}_inferred",
        joints={k: skeleton.joint_names[j] for k, j in joints.items()},
        up=up_name,
        description=f"inferred from the tree, bone lengths, names and motion of {skeleton.name} "
        f"({skeleton.num_joints} joints) by shapecast.retarget.infer_map",
        path=path,
        extra={"inferred": True, "why": why},
    )
