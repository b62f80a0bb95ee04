"""Joint maps inferred from a rig's topology, rest pose and names (``shapecast.retarget.infer_map``):
fixture rigs named in each common convention, the real CMU rigs against their hand-written maps,
the up axis from the rest pose, refusals, and ``--save-map``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from shapecast.body.skeletons import cmu_skeleton
from shapecast.cli.main import main
from shapecast.data.formats.asfamc import read_asf_amc
from shapecast.data.formats.bvh import read_bvh
from shapecast.data.motion import Motion, RigMotion
from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.core import retarget
from shapecast.retarget.infer_map import infer_map, name_side
from shapecast.retarget.joint_map import builtin_map, detect_map, load_joint_map

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"

# A humanoid's rest joints (metres, Y up, facing +Z, left on +X, T-pose), by role; right = mirrored.
_CENTRE = {
    "floor": (0, 0, 0),
    "hips": (0, 0.95, 0),
    "spine_a": (0, 1.05, -0.01),
    "spine_b": (0, 1.17, -0.01),
    "chest": (0, 1.32, 0),
    "neck": (0, 1.50, 0),
    "head": (0, 1.60, 0.01),
    "head_end": (0, 1.78, 0.01),
}
_LEFT = {
    "upleg": (0.09, 0.88, 0),
    "knee": (0.09, 0.48, 0.01),
    "ankle": (0.09, 0.08, -0.02),
    "toe": (0.09, 0.01, 0.12),
    "toe_end": (0.09, 0.01, 0.20),
    "clavicle": (0.04, 1.42, 0),
    "upperarm": (0.17, 1.44, 0),
    "forearm": (0.45, 1.44, 0),
    "hand": (0.70, 1.44, 0),
    "middle1": (0.79, 1.44, 0),
    "middle2": (0.83, 1.44, 0),
    "middle_end": (0.87, 1.44, 0),
    "index1": (0.79, 1.44, 0.03),
    "index_end": (0.86, 1.44, 0.03),
    "thumb1": (0.72, 1.43, 0.04),
    "thumb_end": (0.76, 1.43, 0.07),
}
_PARENT = {
    "hips": "floor",
    "spine_a": "hips",
    "spine_b": "spine_a",
    "chest": "spine_b",
    "neck": "chest",
    "head": "neck",
    "head_end": "head",
    "upleg": "hips",
    "knee": "upleg",
    "ankle": "knee",
    "toe": "ankle",
    "toe_end": "toe",
    "clavicle": "chest",
    "upperarm": "clavicle",
    "forearm": "upperarm",
    "hand": "forearm",
    "middle1": "hand",
    "middle2": "middle1",
    "middle_end": "middle2",
    "index1": "hand",
    "index_end": "index1",
    "thumb1": "hand",
    "thumb_end": "thumb1",
}
# The SMPL joint each role drives (the map a person would write for these names).
_SMPL = {
    "hips": "pelvis",
    "spine_a": "spine1",
    "spine_b": "spine2",
    "chest": "spine3",
    "neck": "neck",
    "head": "head",
    "upleg": "hip",
    "knee": "knee",
    "ankle": "ankle",
    "toe": "foot",
    "clavicle": "collar",
    "upperarm": "shoulder",
    "forearm": "elbow",
    "hand": "wrist",
    "middle1": "hand",
}


def _position(role: str, side: str | None) -> np.ndarray:
    if side is None:
        return np.asarray(_CENTRE[role], float)
    p = np.asarray(_LEFT[role], float)
    return p if side == "L" else p * (-1, 1, 1)


def humanoid(name: str, naming, extras=(), up: str = "y", parent_of=None, edit=None) -> tuple[Skeleton, dict[str, str]]:
    """A fixture rig: ``naming(role, side)`` gives each role's joint name (None: the rig lacks it;
    a missing parent role hands its children to the grandparent); ``extras``: (name, parent name,
    rest position) joints added; ``edit(names, parents, positions)`` may change the lists in place
    (parents given by index, in any order). Returns the skeleton (Z up with ``up="z"``) and the map
    a person would write for it."""
    parent_of = {**_PARENT, **(parent_of or {})}
    joints = [(role, None) for role in _CENTRE] + [(role, side) for side in ("L", "R") for role in _LEFT]
    named: dict[tuple[str, str | None], str] = {}
    names, parents, positions, expected = [], [], [], {}
    for role, side in joints:
        jname = naming(role, side)
        if jname is None:
            continue
        p = parent_of.get(role)
        while p is not None and (p, side if p in _LEFT else None) not in named:
            p = parent_of.get(p)
        parents.append(-1 if p is None else names.index(named[(p, side if p in _LEFT else None)]))
        named[(role, side)] = jname
        names.append(jname)
        positions.append(_position(role, side))
        if role in _SMPL:
            expected[_SMPL[role] if side is None else f"{'left' if side == 'L' else 'right'}_{_SMPL[role]}"] = jname
    for jname, pname, pos in extras:
        names.append(jname)
        parents.append(names.index(pname))
        positions.append(np.asarray(pos, float))
    if edit is not None:
        edit(names, parents, positions)
    pos = np.stack(positions)
    if up == "z":  # Y up -> Z up: (x, y, z) -> (x, -z, y)
        pos = pos[:, [0, 2, 1]] * (1, -1, 1)
    return _tree(name, names, parents, pos), expected


def _tree(name: str, names: list[str], parents: list[int], rest: np.ndarray) -> Skeleton:
    """The skeleton in depth-first order (parents before children, as BVH files have it), offsets
    from the rest positions."""
    order: list[int] = []

    def visit(j):
        order.append(j)
        for c in [c for c, p in enumerate(parents) if p == j]:
            visit(c)

    visit(parents.index(-1))
    new = {j: k for k, j in enumerate(order)}
    par = tuple(-1 if parents[j] < 0 else new[parents[j]] for j in order)
    pos = rest[order]
    offsets = pos.copy()
    for k, p in enumerate(par):
        if p >= 0:
            offsets[k] = pos[k] - pos[p]
    return Skeleton(name, tuple(names[j] for j in order), par, offsets)


def _table(table: dict[str, str], sides=("Left", "Right")):
    def naming(role, side):
        n = table.get(role)
        if n is None or side is None:
            return n
        return n.format(S=sides[0] if side == "L" else sides[1], s=("l" if side == "L" else "r"))

    return naming


HUMANIK = {
    "hips": "Hips",
    "spine_a": "Spine",
    "spine_b": "Spine1",
    "chest": "Spine2",
    "neck": "Neck",
    "head": "Head",
    "head_end": "HeadTop_End",
    "upleg": "{S}UpLeg",
    "knee": "{S}Leg",
    "ankle": "{S}Foot",
    "toe": "{S}ToeBase",
    "toe_end": "{S}Toe_End",
    "clavicle": "{S}Shoulder",
    "upperarm": "{S}Arm",
    "forearm": "{S}ForeArm",
    "hand": "{S}Hand",
    "middle1": "{S}HandMiddle1",
    "middle2": "{S}HandMiddle2",
    "middle_end": "{S}HandMiddle4",
    "index1": "{S}HandIndex1",
    "index_end": "{S}HandIndex4",
    "thumb1": "{S}HandThumb1",
    "thumb_end": "{S}HandThumb4",
}


def _mixamo():
    return humanoid(
        "mixamo", lambda role, side: None if (n := _table(HUMANIK)(role, side)) is None else f"mixamorig:{n}"
    )


def _humanik():
    # MotionBuilder: a Reference joint on the floor, roll bones beside the limbs.
    extras = [
        (f"{s}{b}Roll", f"{s}{b}", _position(r, s[0]))
        for s in ("Left", "Right")
        for b, r in (("Arm", "upperarm"), ("ForeArm", "forearm"), ("UpLeg", "upleg"))
    ]
    return humanoid("humanik", _table({**HUMANIK, "floor": "Reference"}), extras)


def _character_creator():
    t = {
        "floor": "CC_Base_BoneRoot",
        "hips": "CC_Base_Hip",
        "spine_a": "CC_Base_Waist",
        "spine_b": "CC_Base_Spine01",
        "chest": "CC_Base_Spine02",
        "neck": "CC_Base_NeckTwist02",
        "head": "CC_Base_Head",
        "upleg": "CC_Base_{S}_Thigh",
        "knee": "CC_Base_{S}_Calf",
        "ankle": "CC_Base_{S}_Foot",
        "toe": "CC_Base_{S}_ToeBase",
        "clavicle": "CC_Base_{S}_Clavicle",
        "upperarm": "CC_Base_{S}_Upperarm",
        "forearm": "CC_Base_{S}_Forearm",
        "hand": "CC_Base_{S}_Hand",
        "middle1": "CC_Base_{S}_Mid1",
        "middle2": "CC_Base_{S}_Mid2",
        "index1": "CC_Base_{S}_Index1",
        "thumb1": "CC_Base_{S}_Thumb1",
    }
    naming = _table(t, sides=("L", "R"))
    extras = [
        ("CC_Base_NeckTwist01", "CC_Base_Spine02", (0, 1.45, 0)),
        ("CC_Base_FacialBone", "CC_Base_Head", (0, 1.66, 0.06)),
        ("CC_Base_JawRoot", "CC_Base_FacialBone", (0, 1.62, 0.04)),
        ("CC_Base_Tongue01", "CC_Base_JawRoot", (0, 1.61, 0.07)),
    ]
    for s, side in (("L", "L"), ("R", "R")):
        extras += [
            (f"CC_Base_{s}_ThighTwist01", f"CC_Base_{s}_Thigh", _position("upleg", side)),
            (f"CC_Base_{s}_KneeShareBone", f"CC_Base_{s}_Calf", _position("knee", side) + (0, 0, 0.05)),
            (f"CC_Base_{s}_UpperarmTwist01", f"CC_Base_{s}_Upperarm", _position("upperarm", side)),
            (
                f"CC_Base_{s}_UpperarmTwist02",
                f"CC_Base_{s}_Upperarm",
                (_position("upperarm", side) + _position("forearm", side)) / 2,
            ),
            (f"CC_Base_{s}_ElbowShareBone", f"CC_Base_{s}_Forearm", _position("forearm", side)),
        ]

    def edit(
        names, parents, positions
    ):  # the neck chain Spine02 -> NeckTwist01 -> NeckTwist02 -> Head; the legs hang off a Pelvis under the Hip
        parents[names.index("CC_Base_NeckTwist02")] = names.index("CC_Base_NeckTwist01")
        names.append("CC_Base_Pelvis")
        parents.append(names.index("CC_Base_Hip"))
        positions.append(positions[names.index("CC_Base_Hip")])
        for s in ("L", "R"):
            parents[names.index(f"CC_Base_{s}_Thigh")] = len(names) - 1

    return humanoid("cc", naming, extras, edit=edit)


def _unreal():
    t = {
        "floor": "root",
        "hips": "pelvis",
        "spine_a": "spine_01",
        "spine_b": "spine_02",
        "chest": "spine_03",
        "neck": "neck_01",
        "head": "head",
        "upleg": "thigh_{s}",
        "knee": "calf_{s}",
        "ankle": "foot_{s}",
        "toe": "ball_{s}",
        "clavicle": "clavicle_{s}",
        "upperarm": "upperarm_{s}",
        "forearm": "lowerarm_{s}",
        "hand": "hand_{s}",
        "middle1": "middle_01_{s}",
        "middle2": "middle_02_{s}",
        "index1": "index_01_{s}",
        "thumb1": "thumb_01_{s}",
    }
    extras = [
        ("ik_foot_root", "root", (0, 0, 0)),
        ("ik_foot_l", "ik_foot_root", _position("ankle", "L")),
        ("ik_foot_r", "ik_foot_root", _position("ankle", "R")),
        ("ik_hand_root", "root", (0, 0, 0)),
        ("ik_hand_gun", "ik_hand_root", _position("hand", "R")),
        ("ik_hand_l", "ik_hand_gun", _position("hand", "L")),
        ("ik_hand_r", "ik_hand_gun", _position("hand", "R")),
    ]
    for s, side in (("l", "L"), ("r", "R")):
        extras += [
            (f"upperarm_twist_01_{s}", f"upperarm_{s}", _position("upperarm", side)),
            (f"calf_twist_01_{s}", f"calf_{s}", _position("knee", side)),
        ]
    return humanoid("unreal", _table(t), extras, up="z")  # Unreal is Z up


def _vroid():
    t = {
        "floor": "Root",
        "hips": "J_Bip_C_Hips",
        "spine_a": "J_Bip_C_Spine",
        "spine_b": "J_Bip_C_Chest",
        "chest": "J_Bip_C_UpperChest",
        "neck": "J_Bip_C_Neck",
        "head": "J_Bip_C_Head",
        "upleg": "J_Bip_{S}_UpperLeg",
        "knee": "J_Bip_{S}_LowerLeg",
        "ankle": "J_Bip_{S}_Foot",
        "toe": "J_Bip_{S}_ToeBase",
        "clavicle": "J_Bip_{S}_Shoulder",
        "upperarm": "J_Bip_{S}_UpperArm",
        "forearm": "J_Bip_{S}_LowerArm",
        "hand": "J_Bip_{S}_Hand",
        "middle1": "J_Bip_{S}_Middle1",
        "middle2": "J_Bip_{S}_Middle2",
        "index1": "J_Bip_{S}_Index1",
        "thumb1": "J_Bip_{S}_Thumb1",
    }
    # VRoid's secondary (spring) bones: hair strands from the head and a skirt from the hips, as long as limbs.
    extras = [
        ("J_Adj_L_FaceEye", "J_Bip_C_Head", (0.03, 1.65, 0.08)),
        ("J_Sec_Hair1_01", "J_Bip_C_Head", (0.05, 1.7, -0.05)),
        ("J_Sec_Hair2_01", "J_Sec_Hair1_01", (0.08, 1.3, -0.1)),
        ("J_Sec_Hair3_01", "J_Bip_C_Head", (-0.05, 1.7, -0.05)),
        ("J_Sec_Hair4_01", "J_Sec_Hair3_01", (-0.08, 1.3, -0.1)),
        ("J_Sec_L_SkirtBack0_01", "J_Bip_C_Hips", (0.1, 0.9, -0.1)),
        ("J_Sec_L_SkirtBack1_01", "J_Sec_L_SkirtBack0_01", (0.15, 0.5, -0.15)),
    ]
    return humanoid("vroid", _table(t, sides=("L", "R")), extras)


def _vrm_humanoid():
    t = {
        "hips": "hips",
        "spine_a": "spine",
        "spine_b": "chest",
        "chest": "upperChest",
        "neck": "neck",
        "head": "head",
        "upleg": "{x}UpperLeg",
        "knee": "{x}LowerLeg",
        "ankle": "{x}Foot",
        "toe": "{x}Toes",
        "clavicle": "{x}Shoulder",
        "upperarm": "{x}UpperArm",
        "forearm": "{x}LowerArm",
        "hand": "{x}Hand",
        "middle1": "{x}MiddleProximal",
        "middle2": "{x}MiddleIntermediate",
        "middle_end": "{x}MiddleDistal",
        "index1": "{x}IndexProximal",
        "thumb1": "{x}ThumbMetacarpal",
    }

    def naming(role, side):
        n = t.get(role)
        return n if n is None or side is None else n.format(x="left" if side == "L" else "right")

    return humanoid("vrm", naming)


def _upperleg_l():
    # Unity / Blender style, no fingers, no upper chest, arms in an A-pose (45 degrees down).
    t = {
        "hips": "Hips",
        "spine_a": "Spine",
        "chest": "Chest",
        "neck": "Neck",
        "head": "Head",
        "head_end": "Head_end",
        "upleg": "UpperLeg_{S}",
        "knee": "LowerLeg_{S}",
        "ankle": "Foot_{S}",
        "toe": "Toes_{S}",
        "toe_end": "Toes_{S}_end",
        "clavicle": "Shoulder_{S}",
        "upperarm": "UpperArm_{S}",
        "forearm": "LowerArm_{S}",
        "hand": "Hand_{S}",
    }

    def edit(names, parents, positions):  # fingertip ends, each arm swung 45 degrees down about its shoulder
        for s, sign in (("L", 1), ("R", -1)):
            c = np.sqrt(0.5)
            turn = np.array([[c, sign * c, 0], [-sign * c, c, 0], [0, 0, 1]])
            shoulder = positions[names.index(f"UpperArm_{s}")]
            for n in (f"LowerArm_{s}", f"Hand_{s}"):
                positions[names.index(n)] = shoulder + turn @ (positions[names.index(n)] - shoulder)
            names.append(f"Hand_{s}_end")
            parents.append(names.index(f"Hand_{s}"))
            positions.append(positions[names.index(f"Hand_{s}")] + turn @ np.array([sign * 0.17, 0, 0]))

    skeleton, expected = humanoid("unity", _table(t, sides=("L", "R")), edit=edit)
    expected["left_hand"], expected["right_hand"] = "Hand_L_end", "Hand_R_end"
    return skeleton, expected


def _nameless():
    # No side, no head names: sides from the toes, the head from the chain's end.
    # The leaves are named as the BVH reader names End Sites: <parent>_end.
    roles = [*_CENTRE, *(f"{r}.{s}" for s in "LR" for r in _LEFT)]
    number = {r: f"j{i:02d}" for i, r in enumerate(roles)}

    def naming(role, side):
        key = role if side is None else f"{role}.{side}"
        if role.endswith("_end"):
            parent = _PARENT[role]
            return number[parent if side is None else f"{parent}.{side}"] + "_end"
        return number[key]

    return humanoid("nameless", naming)


CONVENTIONS = {
    "mixamo": _mixamo,
    "humanik": _humanik,
    "character_creator": _character_creator,
    "unreal_z_up": _unreal,
    "vroid": _vroid,
    "vrm_humanoid": _vrm_humanoid,
    "upperleg_l_a_pose": _upperleg_l,
    "nameless": _nameless,
}


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_inferred_map_of_each_naming_convention_is_the_hand_written_one(convention):
    skeleton, expected = CONVENTIONS[convention]()
    jm = detect_map(skeleton)  # no shipped map fits: inferred
    assert jm.extra.get("inferred")
    assert jm.joints == expected
    assert jm.up == ("z" if convention == "unreal_z_up" else "y")


def test_inferred_map_retargets_the_rest_pose_to_smpl_standing_upright():
    for make in (_mixamo, _unreal):
        skeleton, _ = make()
        t = 3
        rig = RigMotion(
            skeleton, torch.eye(3, dtype=torch.float64).repeat(t, skeleton.num_joints, 1, 1), torch.zeros(t, 3), 30.0
        )
        _, result = retarget(rig)
        from shapecast.body.smpl import smpl_joints_m

        joints = smpl_joints_m(torch.as_tensor(result.motion.poses), None, torch.as_tensor(result.motion.trans))[0]
        head, pelvis, lfoot, rfoot = joints[15], joints[0], joints[10], joints[11]
        assert head[1] - pelvis[1] > 0.4  # SMPL's Y up: the Z-up Unreal rig stands too
        assert lfoot[0] > 0.05 > -0.05 > rfoot[0]  # its left on +X: the rig's left leg drove SMPL's left


@pytest.mark.skipif(not SHARED.exists(), reason="../shared absent")
@pytest.mark.parametrize(
    "file, shipped",
    [
        ("cmu-bvh/01_01.bvh", "cmu_bvh30"),
        ("cmu-bvh/131_01.bvh", "cmu_bvh30b"),
        ("cmu-bvh/salsa/60_01_scaled.bvh", "salsa42"),
    ],
)
def test_inferred_maps_of_the_real_cmu_rigs_equal_the_shipped_maps(file, shipped):
    skeleton = read_bvh(SHARED / file).skeleton
    jm = infer_map(skeleton)
    assert jm.joints == builtin_map(shipped).joints and jm.up == "y"


@pytest.mark.skipif(not SHARED.exists(), reason="../shared absent")
def test_inferred_maps_of_the_cmu_asf_and_38_joint_skeletons_equal_the_shipped_maps():
    asf = SHARED / "cmu-asfamc"
    assert infer_map(cmu_skeleton()).joints == builtin_map("cmu38").joints
    # The ASF rig: the same but for the hand. The shipped cmu_asf reuses cmu38's wrist (lhand) and
    # hand (lfingers), right where lhand sits on the wrist; in the ASF lhand sits 10 cm on, mid-hand,
    # so the joint on the wrist is lwrist and SMPL's hand (the knuckles) takes lhand.
    inferred = infer_map(read_asf_amc(asf / "01.asf", asf / "01_01.amc").skeleton).joints
    shipped = builtin_map("cmu_asf").joints
    hands = {f"{s}_{j}" for s in ("left", "right") for j in ("wrist", "hand")}
    assert {k: v for k, v in inferred.items() if k not in hands} == {k: v for k, v in shipped.items() if k not in hands}
    assert [inferred[f"left_{j}"] for j in ("wrist", "hand")] == ["lwrist", "lhand"]


@pytest.mark.parametrize(
    "name, side",
    [
        ("mixamorig:LeftUpLeg", "left"),
        ("CC_Base_R_Thigh", "right"),
        ("thigh_l", "left"),
        ("J_Bip_R_UpperLeg", "right"),
        ("leftUpperLeg", "left"),
        ("UpperLeg_R", "right"),
        ("LHipJoint", "left"),
        ("lfemur", "left"),
        ("rShin", "right"),
        ("Bip01 L Thigh", "left"),
        ("lowerback", None),
        ("Spine1", None),
        ("ring_01_r", "right"),
        ("LowerLeg", None),
    ],
)
def test_side_from_the_name(name, side):
    assert name_side(name) == side


def _drop(skeleton: Skeleton, names: set[str]) -> Skeleton:
    keep = [
        j
        for j, n in enumerate(skeleton.joint_names)
        if n not in names and not any(a in names for a in _ancestor_names(skeleton, j))
    ]
    return skeleton.subset(keep, skeleton.name)


def _ancestor_names(skeleton: Skeleton, j: int) -> list[str]:
    out = []
    while skeleton.parents[j] >= 0:
        j = skeleton.parents[j]
        out.append(skeleton.joint_names[j])
    return out


def test_refuses_where_it_cannot_decide():
    mixamo, _ = _mixamo()
    armless = _drop(mixamo, {"mixamorig:LeftShoulder", "mixamorig:RightShoulder"})
    with pytest.raises(InputError, match="cannot infer a joint map.*no joint has the three branches of a chest.*--map"):
        infer_map(armless)
    nameless, _ = _nameless()  # no side names and, without toes, nothing says which way it faces
    toeless = _drop(
        nameless, {n for n in nameless.joint_names if nameless.joint_names.index(n) in _toe_joints(nameless)}
    )
    with pytest.raises(InputError, match="cannot tell the left leg from the right"):
        infer_map(toeless)
    lying = Skeleton("lying", mixamo.joint_names, mixamo.parents, mixamo.offsets_m @ _turn_x_deg(50).T)
    with pytest.raises(InputError, match="degrees off every axis"):
        infer_map(lying)


def _toe_joints(skeleton: Skeleton) -> set[int]:
    rest = skeleton.rest_positions_m()
    return {j for j in range(skeleton.num_joints) if rest[j, 1] < 0.05 and rest[j, 2] > 0.05}  # toes and their ends


def _turn_x_deg(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _bvh_text(skeleton: Skeleton, frames: int) -> str:
    """A literal BVH of ``skeleton`` (rest offsets in cm), zero rotations: enough for ``convert``."""
    lines = ["HIERARCHY"]

    def block(j, depth):
        kind = "ROOT" if depth == 0 else "JOINT"
        pad = "\t" * depth
        lines.extend(
            [
                f"{pad}{kind} {skeleton.joint_names[j]}",
                f"{pad}{{",
                f"{pad}\tOFFSET {' '.join(f'{v * 100:.4f}' for v in skeleton.offsets_m[j])}",
            ]
        )
        lines.append(
            f"{pad}\tCHANNELS {6 if depth == 0 else 3} "
            f"{'Xposition Yposition Zposition ' if depth == 0 else ''}Zrotation Xrotation Yrotation"
        )
        kids = skeleton.children(j)
        for c in kids:
            block(c, depth + 1)
        if not kids:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET 0 5 0", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    block(0, 0)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.033333"]
    lines += [" ".join(["0"] * (3 + 3 * skeleton.num_joints))] * frames
    return "\n".join(lines) + "\n"


def test_convert_prints_the_inferred_map_and_save_map_reads_back(tmp_path, capsys):
    skeleton, expected = _character_creator()
    bvh = tmp_path / "cc_take.bvh"
    bvh.write_text(_bvh_text(skeleton, 12))
    saved = tmp_path / "cc_map.yaml"
    with pytest.raises(SystemExit) as code:
        main(["convert", str(bvh), "-o", str(tmp_path / "cc.npz"), "--save-map", str(saved), "-q"])
    assert code.value.code == 0
    out = capsys.readouterr().out
    assert "joint map inferred" in out and "left_hip=CC_Base_L_Thigh" in out and "up y" in out
    loaded = load_joint_map(saved)
    assert loaded.joints == expected and loaded.up == "y"
    # The saved map drives the same conversion as the inferred one.
    with pytest.raises(SystemExit) as code:
        main(["convert", str(bvh), "-o", str(tmp_path / "cc2.npz"), "--map", str(saved), "-q"])
    assert code.value.code == 0
    np.testing.assert_allclose(
        Motion.load(tmp_path / "cc2.npz").poses, Motion.load(tmp_path / "cc.npz").poses, atol=1e-6
    )


def test_pack_bvh_prints_each_inferred_map_once(tmp_path, capsys):
    skeleton, _ = _mixamo()
    for i in range(2):
        (tmp_path / "takes" / "train").mkdir(parents=True, exist_ok=True)
        (tmp_path / "takes" / "train" / f"take{i}.bvh").write_text(_bvh_text(skeleton, 30))
    with pytest.raises(SystemExit) as code:
        main(["pack", "bvh", str(tmp_path / "takes"), "-o", str(tmp_path / "t.h5"), "-q", "--fps", "30"])
    assert code.value.code == 0
    captured = capsys.readouterr()
    assert (captured.out + captured.err).count("joint map inferred") == 1
