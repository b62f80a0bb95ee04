"""A joint map for a rig that no shipped map fits, inferred from its topology, rest pose and names.

It works for any humanoid hierarchy, whatever its naming convention (Mixamo ``mixamorig:LeftUpLeg``,
HumanIK / MotionBuilder ``LeftUpLeg``, Character Creator ``CC_Base_L_Thigh``, Unreal ``thigh_l``,
VRoid ``J_Bip_L_UpperLeg``, VRM ``leftUpperLeg``, ``UpperLeg_L``, the CMU rigs, SMPL's own names):

1. Limbs from the topology: walking down from the root, a child whose subtree reaches further than
   a fraction of the rig's size starts a limb; where none does, the limb ends at its farthest leaf.
   A humanoid has five such ends. The three that share a joint below the root's branching are the
   arms and the head (that joint is the chest, SMPL's spine3); the other two are the legs, and
   the joint all five share is the pelvis. Of the three, the head's end lies highest above the
   feet. Subtrees that are not the body are left out: IK helpers (a name with the word ``ik``,
   as Unreal's ``ik_foot_root``) and spring bones (``sec`` as in VRoid's ``J_Sec_Hair1_01``,
   ``hair``, ``skirt``, ``tail``, ``cloth``, ``breast``, ``bust``). Where no threshold gives such
   five ends, the rig is refused.
2. Up from the rest pose: the feet -> head direction, snapped to the nearest signed axis (refused
   if the rest pose stands more than 30 degrees off every axis).
3. Joints along each limb from the rest geometry; joints at one place (zero-length bones) count
   as one, and each role takes the deepest of them (its global rotation holds all their turns, as
   the shipped CMU maps do). Legs: the two longest consecutive segments are thigh and shin (hip,
   knee, ankle), the next joint is SMPL's foot. Arms: the wrist is the first place from which the
   rest of the chain (hand and fingers) is shorter than 15 % of the body's height; elbow and
   shoulder are the places before it; the collar is the first place between the chest and the
   shoulder; SMPL's hand is the wrist's child of the middle finger (by name), else the child
   pointing furthest along the forearm. Spine: the joints between pelvis and chest (two: spine1,
   spine2; one: spine1; more: those nearest SMPL's spine1 and spine2 by height). Head: the first
   joint of the head chain named ``head``, else the chain's first fork, else its end's parent; the
   neck is the head's parent. Twist, roll and share bones on a limb (by name) are skipped.
4. Left and right from the names (``Left``/``L``/``l``/``_l`` in any of the conventions above);
   where the names do not tell, from the rest pose: left = up x forward, forward the way the toes
   point. Refused where neither tells.
"""

from __future__ import annotations

import re
from functools import lru_cache
from itertools import combinations

import numpy as np

from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.joint_map import JointMap

__all__ = ["infer_map", "name_tokens", "name_side"]

_TOKEN = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_HELPER_WORDS = {"twist", "roll", "share", "corrective"}
# Subtrees that are not the body: IK targets (Unreal's ik_foot_root) and secondary "spring" bones
# (VRoid's J_Sec_*, hair, skirts, tails, cloth), which can reach as far as a limb.
_NOT_BODY = {"ik", "sec", "hair", "skirt", "tail", "cloth", "breast", "bust"}
_NOT_HEAD = {"top", "end", "nub", "tip", "site"}
_MIDDLE = {"middle", "mid"}
# Body words that a lower-case side letter may stand before, glued: CMU's lfemur, rhand, lThigh.
_BODY_WORDS = (
    "hip", "thigh", "femur", "upleg", "knee", "shin", "tibia", "calf", "leg", "ankle", "foot", "toe", "ball", "buttock",
    "collar", "clavicle", "shoulder", "shldr", "humerus", "arm", "elbow", "forearm", "radius", "wrist", "hand", "finger",
    "thumb", "index", "mid", "ring", "pinky", "eye",
)  # fmt: skip
_LIMB_FRACTIONS = (0.1, 0.07, 0.05, 0.035)  # of the rest pose's bounding-box diagonal
_WRIST_REACH = 0.15  # the hand and fingers beyond the wrist: shorter than this fraction of the height
_SAME_PLACE = 0.005  # joints closer than this fraction of the height are one place
_MAX_TILT_DEG = 30.0


def name_tokens(name: str) -> list[str]:
    """The lower-case words of a joint name: namespaces (``mixamorig:``, ``Armature|``) dropped,
    split at separators, case changes and digits (``CC_Base_L_Thigh`` -> cc, base, l, thigh)."""
    name = re.split(r"[:|]", name)[-1]
    return [t.lower() for t in _TOKEN.findall(re.sub(r"[^A-Za-z0-9]+", " ", name))]


def name_side(name: str) -> str | None:
    """``left``, ``right`` or None, by the name's words (``Left``, ``L``, ``_l``, CMU's ``lfemur``)."""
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
    """Heights of SMPL's spine1 and spine2 between pelvis (0) and spine3 (1), mean shape."""
    from shapecast.body.smpl import smpl_skeleton

    y = smpl_skeleton().rest_positions_m()[:, 1]
    return float((y[3] - y[0]) / (y[9] - y[0])), float((y[6] - y[0]) / (y[9] - y[0]))


class _Rig:
    """The rest geometry and tree of a skeleton, the subtrees that are not the body left out."""

    def __init__(self, skeleton: Skeleton, path):
        self.sk, self.path = skeleton, path
        self.names = skeleton.joint_names
        self.parents = skeleton.parents
        self.rest = skeleton.rest_positions_m()
        self.tokens = [name_tokens(n) for n in self.names]
        n = skeleton.num_joints
        self.kept = [True] * n
        for j, p in enumerate(self.parents):  # parents come first: a kept flag is final when read
            self.kept[j] = not _NOT_BODY & set(self.tokens[j]) and (p < 0 or self.kept[p])
        self.kids: list[list[int]] = [[] for _ in range(n)]
        for j, p in enumerate(self.parents):
            if p >= 0 and self.kept[j]:
                self.kids[p].append(j)
        self.bone = np.linalg.norm(skeleton.offsets_m, axis=1)
        self.bone[[j for j, p in enumerate(self.parents) if p < 0]] = 0.0
        self.reach = np.zeros(n)  # longest path length below each joint
        self.far = list(range(n))  # the leaf at its end
        for j in reversed(range(n)):
            for c in self.kids[j]:
                if self.bone[c] + self.reach[c] > self.reach[j]:
                    self.reach[j], self.far[j] = self.bone[c] + self.reach[c], self.far[c]
        kept_rest = self.rest[self.kept]
        self.size = float(np.linalg.norm(np.ptp(kept_rest, axis=0)))

    def refuse(self, why: str) -> InputError:
        return InputError(
            f"cannot infer a joint map for this {self.sk.num_joints}-joint rig ({', '.join(self.names[:5])}, ...): {why}; "
            "pass one with --map map.yaml",
            self.path,
        )

    def chain(self, top: int, j: int) -> list[int]:
        """Joints from below ``top`` down to ``j`` (inclusive), top first."""
        out = []
        while j != top:
            if j < 0:
                raise ValueError("not below")
            out.append(j)
            j = self.parents[j]
        return out[::-1]

    def ancestors(self, j: int) -> list[int]:
        out = [j]
        while self.parents[out[-1]] >= 0:
            out.append(self.parents[out[-1]])
        return out

    def lca(self, joints) -> int:
        common = set(self.ancestors(joints[0]))
        for j in joints[1:]:
            common &= set(self.ancestors(j))
        return max(common)  # parents precede children: the deepest common ancestor has the largest index

    def is_below(self, j: int, top: int) -> bool:
        return top in self.ancestors(j)

    def helper(self, j: int) -> bool:
        return any(t in _HELPER_WORDS for t in self.tokens[j])

    def limb_ends(self, threshold: float) -> list[int]:
        root = next(j for j, p in enumerate(self.parents) if p < 0)
        out, todo = [], [root]
        while todo:
            j = todo.pop()
            big = [c for c in self.kids[j] if self.bone[c] + self.reach[c] > threshold]
            if big:
                todo.extend(reversed(big))
            else:
                out.append(self.far[j])
        return out

    def places(self, origin: int, chain: list[int], height: float, skip_helpers: bool) -> list[tuple[np.ndarray, list[int]]]:
        """``chain`` grouped into places: [(position, joints there, in chain order)], the first the
        place of ``origin`` (with the chain's joints that sit on it)."""
        out = [(self.rest[origin], [])]
        for j in chain:
            if skip_helpers and self.helper(j):
                continue
            if np.linalg.norm(self.rest[j] - out[-1][0]) <= _SAME_PLACE * height:
                out[-1][1].append(j)
            else:
                out.append((self.rest[j], [j]))
        return out


def _side_by_names(rig: _Rig, chain: list[int]) -> str | None:
    votes = [s for s in (name_side(rig.names[j]) for j in chain) if s]
    if votes and votes.count(votes[0]) == len(votes):
        return votes[0]
    return None


def _assign_sides(rig: _Rig, chains: list[list[int]], anchors: list[int], left_dir: np.ndarray | None, what: str) -> tuple[int, int]:
    """Indices (left, right) into ``chains`` (two limbs), by names, else by ``anchors`` along ``left_dir``."""
    by_name = [_side_by_names(rig, c) for c in chains]
    if sorted(s or "" for s in by_name) == ["left", "right"]:
        return (0, 1) if by_name[0] == "left" else (1, 0)
    if left_dir is None:
        raise rig.refuse(f"cannot tell the left {what} from the right: the names do not say and the rest pose has no toes pointing forward")
    a, b = (rig.rest[anchors[0]] @ left_dir, rig.rest[anchors[1]] @ left_dir)
    return (0, 1) if a > b else (1, 0)


def _leg(rig: _Rig, pelvis: int, end: int, height: float) -> dict[str, int]:
    places = rig.places(pelvis, rig.chain(pelvis, end), height, skip_helpers=True)
    if len(places) < 4:
        raise rig.refuse(f"the leg ending at {rig.names[end]!r} has fewer than three joints below the pelvis")
    seg = [float(np.linalg.norm(places[i][0] - places[i - 1][0])) for i in range(1, len(places))]
    k = max(range(1, len(seg)), key=lambda i: seg[i - 1] + seg[i])  # places k-1 -> k -> k+1: thigh, shin
    hip, knee, ankle = places[k - 1][1], places[k][1], places[k + 1][1]
    if not hip:
        raise rig.refuse(f"the leg ending at {rig.names[end]!r} has no hip joint apart from the pelvis")
    out = {"hip": hip[-1], "knee": knee[-1], "ankle": ankle[-1]}
    if k + 2 < len(places):
        out["foot"] = places[k + 2][1][-1]
    return out


def _arm(rig: _Rig, chest: int, end: int, height: float) -> dict[str, int]:
    places = rig.places(chest, rig.chain(chest, end), height, skip_helpers=True)
    seg = [0.0] + [float(np.linalg.norm(places[i][0] - places[i - 1][0])) for i in range(1, len(places))]
    beyond = np.cumsum(seg[::-1])[::-1] - np.asarray(seg)  # chain length from each place to the end
    w = next((i for i in range(2, len(places)) if beyond[i] <= _WRIST_REACH * height), None)
    if w is None or not places[w - 2][1]:
        raise rig.refuse(f"the arm ending at {rig.names[end]!r} has no shoulder, elbow and wrist")
    out = {"shoulder": places[w - 2][1][-1], "elbow": places[w - 1][1][-1], "wrist": places[w][1][-1]}
    collar = next((p[1][-1] for p in places[: w - 2] if p[1]), None)
    if collar is not None:
        out["collar"] = collar
    wrist = out["wrist"]
    fingers = [c for c in rig.kids[wrist] if not rig.helper(c)]
    middle = [c for c in fingers if _MIDDLE & set(rig.tokens[c])]
    if middle:
        out["hand"] = middle[0]
    elif fingers:
        forearm = rig.rest[wrist] - rig.rest[out["elbow"]]

        def along(c: int) -> float:
            d = rig.rest[rig.far[c]] - rig.rest[wrist]
            return float(d @ forearm / (np.linalg.norm(d) * np.linalg.norm(forearm) + 1e-12))

        out["hand"] = max(fingers, key=along)
    return out


def _spine(rig: _Rig, pelvis: int, chest: int, up: np.ndarray) -> dict[str, int]:
    between = rig.chain(pelvis, chest)[:-1]
    if len(between) <= 2:
        return dict(zip(("spine1", "spine2"), between))
    rise = max(float((rig.rest[chest] - rig.rest[pelvis]) @ up), 1e-9)
    h = [(rig.rest[j] - rig.rest[pelvis]) @ up / rise for j in between]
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


def _limbs(rig: _Rig, ends: list[int]) -> tuple[int, int, list[int], list[int]] | None:
    """(pelvis, chest, [leg ends], [arm and head ends]) for five limb ends, or None if they are not a humanoid's."""
    if len(ends) != 5:
        return None
    pelvis = rig.lca(ends)
    found = []
    for trio in combinations(range(5), 3):
        top = rig.lca([ends[i] for i in trio])
        others = [ends[i] for i in range(5) if i not in trio]
        if top != pelvis and not any(rig.is_below(o, top) for o in others):
            found.append((top, others, [ends[i] for i in trio]))
    if len(found) != 1:
        return None
    chest, legs, upper = found[0]
    return pelvis, chest, legs, upper


def infer_map(skeleton: Skeleton, path: str | None = None) -> JointMap:
    """The joint map of a humanoid ``skeleton`` (see the module docstring); InputError where it
    cannot decide, saying why."""
    rig = _Rig(skeleton, path)
    limbs = None
    for fraction in _LIMB_FRACTIONS:
        ends = rig.limb_ends(fraction * rig.size)
        limbs = _limbs(rig, ends)
        if limbs is not None:
            break
    if limbs is None:
        ends = rig.limb_ends(_LIMB_FRACTIONS[0] * rig.size)
        shown = ", ".join(repr(rig.names[e]) for e in ends[:8])
        raise rig.refuse(f"its limbs end at {len(ends)} places ({shown}), not at two feet, two hands and a head")
    pelvis, chest, legs, upper = limbs

    feet = rig.rest[legs].mean(axis=0)
    up0 = rig.rest[chest] - feet
    head_end = max(upper, key=lambda e: (rig.rest[e] - rig.rest[chest]) @ up0)
    arms = [e for e in upper if e != head_end]
    up_vec = rig.rest[head_end] - feet
    height = float(np.linalg.norm(up_vec))
    if height <= 0:
        raise rig.refuse("its head end and feet coincide at rest")
    axis = int(np.argmax(np.abs(up_vec)))
    if abs(up_vec[axis]) < np.cos(np.radians(_MAX_TILT_DEG)) * height:
        raise rig.refuse(f"its rest pose stands more than {_MAX_TILT_DEG:g} degrees off every axis (feet -> head {np.round(up_vec / height, 2)})")
    up = np.zeros(3)
    up[axis] = np.sign(up_vec[axis])
    up_name = ("-" if up_vec[axis] < 0 else "") + "xyz"[axis]

    leg = [_leg(rig, pelvis, e, height) for e in legs]
    arm = [_arm(rig, chest, e, height) for e in arms]
    toes = [rig.rest[e] - rig.rest[lg["ankle"]] for e, lg in zip(legs, leg)]
    forward = np.mean([t - (t @ up) * up for t in toes], axis=0)
    left_dir = np.cross(up, forward / np.linalg.norm(forward)) if np.linalg.norm(forward) > 0.02 * height else None
    leg_chains = [rig.chain(pelvis, e) for e in legs]
    arm_chains = [rig.chain(chest, e) for e in arms]
    if np.linalg.norm(rig.rest[leg[0]["hip"]] - rig.rest[leg[1]["hip"]]) < _SAME_PLACE * height:
        raise rig.refuse(f"its two hips ({rig.names[leg[0]['hip']]!r}, {rig.names[leg[1]['hip']]!r}) are at one place at rest")
    li, ri = _assign_sides(rig, leg_chains, [lg["hip"] for lg in leg], left_dir, "leg")
    la, ra = _assign_sides(rig, arm_chains, [a["shoulder"] for a in arm], left_dir, "arm")

    joints: dict[str, int] = {"pelvis": pelvis, "spine3": chest, **_spine(rig, pelvis, chest, up), **_head(rig, chest, head_end)}
    for side, i in (("left", li), ("right", ri)):
        joints.update({f"{side}_{role}": j for role, j in leg[i].items()})
    for side, i in (("left", la), ("right", ra)):
        joints.update({f"{side}_{role}": j for role, j in arm[i].items()})
    return JointMap(
        name=f"{skeleton.name}_inferred",
        joints={k: skeleton.joint_names[j] for k, j in joints.items()},
        up=up_name,
        description=f"inferred from the names and rest pose of {skeleton.name} ({skeleton.num_joints} joints) by shapecast.retarget.infer_map",
        path=path,
        extra={"inferred": True},
    )
