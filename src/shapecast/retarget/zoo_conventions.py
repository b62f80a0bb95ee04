"""The naming tables of the rig zoo (``shapecast.retarget.zoo``): what each real take's joints are
(their roles), and how each production tool names, nests, orients and writes those roles.

Names are templates: ``{Left}``, ``{L}``, ``{l}``, ``{left}`` become the side's word (Left / L /
l / left, Right / R / r / right); clutter words ``{Word}`` (CamelCase), ``{word}`` (snake_case) and
``{camel}`` (lowerCamel) come from ``shapecast.retarget.zoo``. Offsets of added joints are in the
takes' rest axes (x left, y up, z forward: every take here; mirrored for the right side), metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Convention", "CONVENTIONS", "TAKES", "TAKE_ROLES", "FINGERS"]

FINGERS = ("thumb", "index", "mid", "ring", "pinky")
"""Finger roles are ``<finger><segment>`` (``mid1``); a convention names them by its finger template."""


_SIDES = (
    ("left", dict(Left="Left", L="L", l="l", left="left")),
    ("right", dict(Left="Right", L="R", l="r", left="right")),
)


def _sided(table: dict[str, str]) -> dict[str, str]:
    """Role table with side templates -> both sides: ``{"{Left}UpLeg": "thigh"}`` ->
    ``{"LeftUpLeg": "left.thigh", "RightUpLeg": "right.thigh"}``."""
    return {name.format(**keys): f"{side}.{role}" for side, keys in _SIDES for name, role in table.items()}


# Each take's joints by role (original joint name -> role, sided ones as "left.<role>"). Joints not
# listed are End Sites (leaves ``<parent>_end``) and stay End Sites of the renamed parent. Centre
# roles: hips, waist, spine, chest, neck, neck_upper, head; sided: hip_helper (the zero-length or
# short joint between root and thigh), thigh, shin, foot, toe, collar, upperarm, forearm, wrist (a
# joint at the wrist above the hand: CMU's carries the forearm's twist, and its thumb), hand (the
# joint whose rotation bends the hand: the one the take's own map gives SMPL's wrist), eye, and
# the fingers' segments (thumb1, mid2, ...). A tool names the wrist role as its twist / roll /
# wrist helper in the chain.
_CMU_BVH = {
    "Hips": "hips",
    "LowerBack": "waist",
    "Spine": "spine",
    "Spine1": "chest",
    "Neck": "neck",
    "Neck1": "neck_upper",
    "Head": "head",
    **_sided(
        {
            "{L}HipJoint": "hip_helper",
            "{Left}UpLeg": "thigh",
            "{Left}Leg": "shin",
            "{Left}Foot": "foot",
            "{Left}ToeBase": "toe",
            "{Left}Shoulder": "collar",
            "{Left}Arm": "upperarm",
            "{Left}ForeArm": "forearm",
            "{Left}Hand": "wrist",
            "{Left}FingerBase": "hand",
            "{L}Fingers": "mid1",
            "{L}Thumb": "thumb1",
        }
    ),
}
_CMU_BVH_B = {
    "Hips": "hips",
    "lowerback": "waist",
    "Chest": "spine",
    "Chest2": "chest",
    "lowerneck": "neck",
    "Neck": "neck_upper",
    "Head": "head",
    **_sided(
        {
            "{L}HipJoint": "hip_helper",
            "{Left}Hip": "thigh",
            "{Left}Knee": "shin",
            "{Left}Ankle": "foot",
            "{Left}Toe": "toe",
            "{Left}Collar": "collar",
            "{Left}Shoulder": "upperarm",
            "{Left}Elbow": "forearm",
            "{Left}Wrist": "wrist",
            "{l}hand": "hand",
            "{L}Fingers": "mid1",
            "{L}Thumb": "thumb1",
        }
    ),
}
_CMU_ASF = {
    "root": "hips",
    "lowerback": "waist",
    "upperback": "spine",
    "thorax": "chest",
    "lowerneck": "neck",
    "upperneck": "neck_upper",
    "head": "head",
    **_sided(
        {
            "{l}hipjoint": "hip_helper",
            "{l}femur": "thigh",
            "{l}tibia": "shin",
            "{l}foot": "foot",
            "{l}toes": "toe",
            "{l}clavicle": "collar",
            "{l}humerus": "upperarm",
            "{l}radius": "forearm",
            "{l}wrist": "wrist",
            "{l}hand": "hand",
            "{l}fingers": "mid1",
            "{l}thumb": "thumb1",
        }
    ),
}
_SALSA = {
    "hip": "hips",
    "abdomen": "waist",
    "chest": "chest",
    "neck": "neck",
    "head": "head",
    **_sided(
        {
            "{l}Buttock": "hip_helper",
            "{l}Thigh": "thigh",
            "{l}Shin": "shin",
            "{l}Foot": "foot",
            "{l}Foot_end": "toe",
            "{l}Collar": "collar",
            "{l}Shldr": "upperarm",
            "{l}ForeArm": "forearm",
            "{l}Hand": "hand",
            "{left}Eye": "eye",
            **{f"{{l}}{f.capitalize()}{n}": f"{f}{n}" for f in FINGERS for n in (1, 2)},
        }
    ),
}

TAKES = (
    "cmu-bvh/01_01.bvh",
    "cmu-asfamc/01_01.amc",
    "cmu-bvh/131_01.bvh",
    "cmu-bvh/salsa/60_01_scaled.bvh",
    "cmu-bvh/salsa/60_03_scaled.bvh",
)
"""The real takes the zoo rewrites (paths under ../shared/data), in the order rigs take them."""
TAKE_ROLES = {TAKES[0]: _CMU_BVH, TAKES[1]: _CMU_ASF, TAKES[2]: _CMU_BVH_B, TAKES[3]: _SALSA, TAKES[4]: _SALSA}


@dataclass(frozen=True)
class Convention:
    """How one tool exports a humanoid.

    key, tool; up ("y"/"z") and unit_m (metres per file unit) of its files; euler: its BVH rotation
    channel order ("ZXY": ``Zrotation Xrotation Yrotation``), euler_roles: other orders for some
    roles; placeholder: the name of a static root above the hips (in its own exports where
    ``placeholder_clean``, else only in the messy variant); rest: its own rest convention
    ("original": the take's, "apose": arms 45 degrees down, "local_x": every joint's main child
    along its local +x, the pose in the channels); channels: "root" (position channels on the root
    and on joints that translate) or "all" (six on every joint, as MotionBuilder writes).
    names: role -> name; fingers: (template with {Finger} and {Seg}, the five fingers' words, the
    three segments' words); style: (sided, centre) templates of the clutter words.
    inserts: (name, parent, children, fraction) joints put into the chain, carrying no rotation:
    between ``parent`` and ``children`` (which must all be its children), at ``fraction`` of the
    first child's offset; leaves: (name, parent, bone child or "", fraction, offset_m) leaf joints
    at ``fraction`` along the bone to that child plus ``offset_m`` (with a bone child they twist
    about it); follows: (name, parent, target or "") joints that follow ``target``'s world
    position and orientation (IK targets; "" stays at the parent). Each is skipped where its
    parent or children are missing or its name exists. clutter: which generic clutter
    (``shapecast.retarget.zoo.CLUTTER``) the tool's own exports carry.
    """

    key: str
    tool: str
    up: str
    unit_m: float
    euler: str
    names: dict[str, str]
    fingers: tuple[str, tuple[str, ...], tuple[str, ...]]
    style: tuple[str, str]
    placeholder: str
    placeholder_clean: bool = False
    rest: str = "original"
    channels: str = "root"
    euler_roles: dict[str, str] = field(default_factory=dict)
    inserts: tuple[tuple[str, str, tuple[str, ...], float], ...] = ()
    leaves: tuple[tuple[str, str, str, float, tuple[float, float, float]], ...] = ()
    follows: tuple[tuple[str, str, str], ...] = ()
    clutter: tuple[str, ...] = ()


_NONE = (0.0, 0.0, 0.0)
_ONE_TO_THREE = ("1", "2", "3")
_FIVE = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_LIMBS = (("thigh", "shin"), ("shin", "foot"), ("upperarm", "forearm"), ("forearm", "hand"))
"""The limb bones (role, its child's role) that carry twist bones."""


def _roles(centre: dict[str, str], sided: dict[str, str]) -> dict[str, str]:
    """Role -> name for the centre roles and, as "left.<role>" / "right.<role>", the sided templates."""
    return {
        **centre,
        **{f"{side}.{role}": name.format(**keys) for side, keys in _SIDES for role, name in sided.items()},
    }


def _fill(value, keys: dict[str, str]):
    """A table field with side templates filled in: a name, or a tuple of names; numbers unchanged."""
    if isinstance(value, str):
        return value.format(**keys)
    if isinstance(value, tuple) and value and all(isinstance(v, str) for v in value):
        return tuple(v.format(**keys) for v in value)
    return value


def _both(rows: tuple) -> tuple:
    """Table rows with side templates in their names -> one row per side (a leaf's offset mirrored in x)."""
    out = []
    for side, keys in _SIDES:
        for row in rows:
            new = [_fill(v, keys) for v in row]
            if len(row) == 5 and side == "right":
                new[4] = (-row[4][0], row[4][1], row[4][2])
            out.append(tuple(new))
    return tuple(out)


def _twists(
    sided: dict[str, str], pattern: str, words: tuple[str, ...], fractions: tuple[float, ...] = (0.25, 0.6)
) -> tuple:
    """Twist leaves on both sides along each limb bone of ``_LIMBS``, named ``pattern`` with {bone}
    (that bone's word in ``words``) and {n} (1, 2, ...), side templates kept for ``_both``."""
    rows = []
    for word, (role, child) in zip(words, _LIMBS):
        for k, f in enumerate(fractions):
            rows.append(
                (pattern.replace("{bone}", word).replace("{n}", str(k + 1)), sided[role], sided[child], f, _NONE)
            )
    return _both(tuple(rows))


def _between(names: dict[str, str], name: str, parent: str, child: str, fraction: float = 0.5) -> tuple:
    """An insert between two centre roles (where the take lacks the joint between them)."""
    return (name, names[parent], (names[child],), fraction)


_CC_S = {
    "hip_helper": "CC_Base_{L}_ThighRoot",
    "thigh": "CC_Base_{L}_Thigh",
    "shin": "CC_Base_{L}_Calf",
    "foot": "CC_Base_{L}_Foot",
    "toe": "CC_Base_{L}_ToeBase",
    "collar": "CC_Base_{L}_Clavicle",
    "upperarm": "CC_Base_{L}_Upperarm",
    "forearm": "CC_Base_{L}_Forearm",
    "wrist": "CC_Base_{L}_ForearmTwist03",
    "hand": "CC_Base_{L}_Hand",
    "eye": "CC_Base_{L}_Eye",
}
_CC = _roles(
    {
        "hips": "CC_Base_Hip",
        "waist": "CC_Base_Waist",
        "spine": "CC_Base_Spine01",
        "chest": "CC_Base_Spine02",
        "neck": "CC_Base_NeckTwist01",
        "neck_upper": "CC_Base_NeckTwist02",
        "head": "CC_Base_Head",
    },
    _CC_S,
)
_MIXAMO = _roles(
    {
        "hips": "mixamorig:Hips",
        "waist": "mixamorig:Spine",
        "spine": "mixamorig:Spine1",
        "chest": "mixamorig:Spine2",
        "neck": "mixamorig:Neck",
        "neck_upper": "mixamorig:Neck1",
        "head": "mixamorig:Head",
    },
    {
        "hip_helper": "mixamorig:{Left}UpLegRoot",
        "thigh": "mixamorig:{Left}UpLeg",
        "shin": "mixamorig:{Left}Leg",
        "foot": "mixamorig:{Left}Foot",
        "toe": "mixamorig:{Left}ToeBase",
        "collar": "mixamorig:{Left}Shoulder",
        "upperarm": "mixamorig:{Left}Arm",
        "forearm": "mixamorig:{Left}ForeArm",
        "wrist": "mixamorig:{Left}ForeArmRoll",
        "hand": "mixamorig:{Left}Hand",
        "eye": "mixamorig:{Left}Eye",
    },
)
_UNREAL_S = {
    "hip_helper": "thigh_root_{l}",
    "thigh": "thigh_{l}",
    "shin": "calf_{l}",
    "foot": "foot_{l}",
    "toe": "ball_{l}",
    "collar": "clavicle_{l}",
    "upperarm": "upperarm_{l}",
    "forearm": "lowerarm_{l}",
    "wrist": "lowerarm_twist_03_{l}",
    "hand": "hand_{l}",
    "eye": "eye_{l}",
}
_UNREAL = _roles(
    {
        "hips": "pelvis",
        "waist": "spine_01",
        "spine": "spine_03",
        "chest": "spine_05",
        "neck": "neck_01",
        "neck_upper": "neck_02",
        "head": "head",
    },
    _UNREAL_S,
)
_ROKOKO = _roles(
    {
        "hips": "Hips",
        "waist": "Spine1",
        "spine": "Spine2",
        "chest": "Spine4",
        "neck": "Neck",
        "neck_upper": "Neck1",
        "head": "Head",
    },
    {
        "hip_helper": "{Left}HipJoint",
        "thigh": "{Left}Thigh",
        "shin": "{Left}Shin",
        "foot": "{Left}Foot",
        "toe": "{Left}Toe",
        "collar": "{Left}Shoulder",
        "upperarm": "{Left}Arm",
        "forearm": "{Left}ForeArm",
        "wrist": "{Left}ForeArmTwist",
        "hand": "{Left}Hand",
        "eye": "{Left}Eye",
    },
)
_XSENS = _roles(
    {
        "hips": "Pelvis",
        "waist": "L5",
        "spine": "L3",
        "chest": "T8",
        "neck": "Neck",
        "neck_upper": "Neck1",
        "head": "Head",
    },
    {
        "hip_helper": "{Left}Hip",
        "thigh": "{Left}UpperLeg",
        "shin": "{Left}LowerLeg",
        "foot": "{Left}Foot",
        "toe": "{Left}Toe",
        "collar": "{Left}Shoulder",
        "upperarm": "{Left}UpperArm",
        "forearm": "{Left}ForeArm",
        "wrist": "{Left}Wrist",
        "hand": "{Left}Hand",
        "eye": "{Left}Eye",
    },
)
_NEURON = _roles(
    {
        "hips": "Hips",
        "waist": "Spine",
        "spine": "Spine1",
        "chest": "Spine2",
        "neck": "Neck",
        "neck_upper": "Neck1",
        "head": "Head",
    },
    {
        "hip_helper": "{Left}HipJoint",
        "thigh": "{Left}UpLeg",
        "shin": "{Left}Leg",
        "foot": "{Left}Foot",
        "toe": "{Left}FootEnd",
        "collar": "{Left}Shoulder",
        "upperarm": "{Left}Arm",
        "forearm": "{Left}ForeArm",
        "wrist": "{Left}HandRoll",
        "hand": "{Left}Hand",
        "eye": "{Left}Eye",
    },
)
_MOTIVE = _roles(
    {
        "hips": "Skeleton_Hip",
        "waist": "Skeleton_Ab",
        "spine": "Skeleton_Ab2",
        "chest": "Skeleton_Chest",
        "neck": "Skeleton_Neck",
        "neck_upper": "Skeleton_Neck2",
        "head": "Skeleton_Head",
    },
    {
        "hip_helper": "Skeleton_{L}HipJoint",
        "thigh": "Skeleton_{L}Thigh",
        "shin": "Skeleton_{L}Shin",
        "foot": "Skeleton_{L}Foot",
        "toe": "Skeleton_{L}Toe",
        "collar": "Skeleton_{L}Shoulder",
        "upperarm": "Skeleton_{L}UArm",
        "forearm": "Skeleton_{L}FArm",
        "wrist": "Skeleton_{L}Wrist",
        "hand": "Skeleton_{L}Hand",
        "eye": "Skeleton_{L}Eye",
    },
)
_VICON = _roles(
    {
        "hips": "Pelvis",
        "waist": "LowerBack",
        "spine": "UpperBack",
        "chest": "Thorax",
        "neck": "LowerNeck",
        "neck_upper": "UpperNeck",
        "head": "Head",
    },
    {
        "hip_helper": "{L}HipJoint",
        "thigh": "{L}Femur",
        "shin": "{L}Tibia",
        "foot": "{L}Foot",
        "toe": "{L}Toes",
        "collar": "{L}Clavicle",
        "upperarm": "{L}Humerus",
        "forearm": "{L}Radius",
        "wrist": "{L}Wrist",
        "hand": "{L}Hand",
        "eye": "{L}Eye",
    },
)
_DAZ = _roles(
    {
        "hips": "hip",
        "waist": "abdomenLower",
        "spine": "abdomenUpper",
        "chest": "chestLower",
        "neck": "neckLower",
        "neck_upper": "neckUpper",
        "head": "head",
    },
    {
        "hip_helper": "{l}ThighRoot",
        "thigh": "{l}ThighBend",
        "shin": "{l}Shin",
        "foot": "{l}Foot",
        "toe": "{l}Toe",
        "collar": "{l}Collar",
        "upperarm": "{l}ShldrBend",
        "forearm": "{l}ForearmBend",
        "wrist": "{l}ForearmTwist",
        "hand": "{l}Hand",
        "eye": "{l}Eye",
    },
)
_RIGIFY = _roles(
    {
        "hips": "DEF-spine",
        "waist": "DEF-spine.001",
        "spine": "DEF-spine.002",
        "chest": "DEF-spine.003",
        "neck": "DEF-spine.004",
        "neck_upper": "DEF-spine.005",
        "head": "DEF-spine.006",
    },
    {
        "hip_helper": "DEF-pelvis.{L}",
        "thigh": "DEF-thigh.{L}",
        "shin": "DEF-shin.{L}",
        "foot": "DEF-foot.{L}",
        "toe": "DEF-toe.{L}",
        "collar": "DEF-shoulder.{L}",
        "upperarm": "DEF-upper_arm.{L}",
        "forearm": "DEF-forearm.{L}",
        "wrist": "DEF-forearm.{L}.001",
        "hand": "DEF-hand.{L}",
        "eye": "DEF-eye.{L}",
    },
)
_BIPED_S = {
    "hip_helper": "Bip001 {L} ThighRoot",
    "thigh": "Bip001 {L} Thigh",
    "shin": "Bip001 {L} Calf",
    "foot": "Bip001 {L} Foot",
    "toe": "Bip001 {L} Toe0",
    "collar": "Bip001 {L} Clavicle",
    "upperarm": "Bip001 {L} UpperArm",
    "forearm": "Bip001 {L} Forearm",
    "wrist": "Bip001 {L} ForeTwist",
    "hand": "Bip001 {L} Hand",
    "eye": "Bip001 {L} Eye",
}
_BIPED = _roles(
    {
        "hips": "Bip001 Pelvis",
        "waist": "Bip001 Spine1",
        "spine": "Bip001 Spine2",
        "chest": "Bip001 Spine3",
        "neck": "Bip001 Neck1",
        "neck_upper": "Bip001 Neck2",
        "head": "Bip001 Head",
    },
    _BIPED_S,
)
_HUMANIK_S = {
    "hip_helper": "{Left}HipRoot",
    "thigh": "{Left}UpLeg",
    "shin": "{Left}Leg",
    "foot": "{Left}Foot",
    "toe": "{Left}ToeBase",
    "collar": "{Left}Shoulder",
    "upperarm": "{Left}Arm",
    "forearm": "{Left}ForeArm",
    "wrist": "{Left}ForeArmRoll",
    "hand": "{Left}Hand",
    "eye": "{Left}Eye",
}
_HUMANIK = _roles(
    {
        "hips": "Hips",
        "waist": "Spine",
        "spine": "Spine1",
        "chest": "Spine2",
        "neck": "Neck",
        "neck_upper": "Neck1",
        "head": "Head",
    },
    _HUMANIK_S,
)

CONVENTIONS = (
    Convention(
        "cc4",
        "Character Creator 4",
        "y",
        0.01,
        "ZXY",
        _CC,
        ("CC_Base_{L}_{Finger}{Seg}", ("Thumb", "Index", "Mid", "Ring", "Pinky"), _ONE_TO_THREE),
        ("CC_Base_{L}_{Word}", "CC_Base_{Word}"),
        "RL_BoneRoot",
        placeholder_clean=True,
        inserts=(
            ("CC_Base_Pelvis", _CC["hips"], (_CC["left.hip_helper"], _CC["right.hip_helper"]), 0.0),
            _between(_CC, "CC_Base_Spine01", "waist", "chest"),
            _between(_CC, "CC_Base_NeckTwist02", "neck", "head"),
        ),
        leaves=_twists(_CC_S, "CC_Base_{L}_{bone}Twist0{n}", ("Thigh", "Calf", "Upperarm", "Forearm"))
        + _both(
            (
                ("CC_Base_{L}_KneeShareBone", "CC_Base_{L}_Calf", "", 0.0, (0.0, 0.0, 0.05)),
                ("CC_Base_{L}_ElbowShareBone", "CC_Base_{L}_Forearm", "", 0.0, (0.0, 0.0, -0.04)),
                ("CC_Base_{L}_RibsTwist", "CC_Base_Spine02", "", 0.0, (0.08, 0.05, 0.06)),
            )
        ),
        clutter=("fingers", "face", "toes"),
    ),
    Convention(
        "mixamo",
        "Mixamo",
        "y",
        0.01,
        "ZYX",
        _MIXAMO,
        ("mixamorig:{Left}Hand{Finger}{Seg}", _FIVE, _ONE_TO_THREE),
        ("mixamorig:{Left}{Word}", "mixamorig:{Word}"),
        "Armature",
        inserts=(_between(_MIXAMO, "mixamorig:Spine1", "waist", "chest"),),
        leaves=(("mixamorig:HeadTop_End", _MIXAMO["head"], "", 0.0, (0.0, 0.18, 0.0)),),
        clutter=("fingers",),
    ),
    Convention(
        "unreal",
        "Unreal Engine 5 (Manny)",
        "z",
        0.01,
        "ZYX",
        _UNREAL,
        ("{Finger}_0{Seg}_{l}", tuple(f.lower() for f in _FIVE), _ONE_TO_THREE),
        ("{word}_{l}", "{word}"),
        "root",
        placeholder_clean=True,
        rest="apose",
        inserts=(
            _between(_UNREAL, "spine_03", "waist", "chest"),
            ("spine_02", "spine_01", ("spine_03",), 0.5),
            ("spine_04", "spine_03", ("spine_05",), 0.5),
            _between(_UNREAL, "neck_02", "neck", "head"),
        ),
        leaves=_twists(_UNREAL_S, "{bone}_twist_0{n}_{l}", ("thigh", "calf", "upperarm", "lowerarm")),
        follows=(
            ("ik_foot_root", "root", ""),
            ("ik_foot_l", "ik_foot_root", "foot_l"),
            ("ik_foot_r", "ik_foot_root", "foot_r"),
            ("ik_hand_root", "root", ""),
            ("ik_hand_gun", "ik_hand_root", "hand_r"),
            ("ik_hand_l", "ik_hand_gun", "hand_l"),
            ("ik_hand_r", "ik_hand_gun", "hand_r"),
            ("interaction", "root", ""),
            ("center_of_mass", "root", "pelvis"),
        ),
        clutter=("fingers",),
    ),
    Convention(
        "rokoko",
        "Rokoko Studio",
        "y",
        0.01,
        "ZXY",
        _ROKOKO,
        ("{Left}Finger{Finger}{Seg}", ("1", "2", "3", "4", "5"), ("Proximal", "Medial", "Distal")),
        ("{Left}{Word}", "{Word}"),
        "Root",
        inserts=(_between(_ROKOKO, "Spine2", "waist", "chest"), ("Spine3", "Spine2", ("Spine4",), 0.5)),
        leaves=_both((("{Left}ToeEnd", "{Left}Toe", "", 0.0, (0.0, 0.0, 0.05)),))
        + (("HeadEnd", "Head", "", 0.0, (0.0, 0.18, 0.0)),),
    ),
    Convention(
        "xsens",
        "Xsens MVN",
        "y",
        0.01,
        "ZXY",
        _XSENS,
        ("{Left}{Finger}{Seg}", ("First", "Second", "Third", "Fourth", "Fifth"), ("MC", "PP", "DP")),
        ("{Left}{Word}", "{Word}"),
        "joint_Root",
        inserts=(_between(_XSENS, "L3", "waist", "chest"), ("T12", "L3", ("T8",), 0.5)),
    ),
    Convention(
        "neuron",
        "Perception Neuron (Axis Studio)",
        "y",
        0.01,
        "YXZ",
        _NEURON,
        ("{Left}Hand{Finger}{Seg}", _FIVE, _ONE_TO_THREE),
        ("{Left}{Word}", "{Word}"),
        "Reference",
        inserts=(
            _between(_NEURON, "Spine1", "waist", "chest"),
            ("Spine3", "Spine2", ("Neck", "LeftShoulder", "RightShoulder"), 0.5),
        ),
        clutter=("fingers",),
    ),
    Convention(
        "motive",
        "OptiTrack Motive",
        "y",
        1.0,
        "ZXY",
        _MOTIVE,
        ("Skeleton_{L}{Finger}{Seg}", _FIVE, _ONE_TO_THREE),
        ("Skeleton_{L}{Word}", "Skeleton_{Word}"),
        "Skeleton",
    ),
    Convention(
        "vicon",
        "Vicon Shogun / Nexus",
        "z",
        0.001,
        "XYZ",
        _VICON,
        ("{L}{Finger}{Seg}", _FIVE, _ONE_TO_THREE),
        ("{L}{Word}", "{Word}"),
        "World",
        inserts=(_between(_VICON, "UpperBack", "waist", "chest"),),
    ),
    Convention(
        "daz",
        "Daz Studio (Genesis 8)",
        "y",
        0.01,
        "YZX",
        _DAZ,
        ("{l}{Finger}{Seg}", ("Thumb", "Index", "Mid", "Ring", "Pinky"), _ONE_TO_THREE),
        ("{l}{Word}", "{camel}"),
        "Genesis8Male",
        rest="apose",
        euler_roles={"collar": "XYZ", "upperarm": "XYZ", "forearm": "XZY", "hand": "XZY"},
        inserts=(
            ("pelvis", "hip", ("lThighRoot", "rThighRoot"), 0.0),
            _between(_DAZ, "abdomenUpper", "waist", "chest"),
            ("chestUpper", "chestLower", ("neckLower", "lCollar", "rCollar"), 0.5),
            _between(_DAZ, "neckUpper", "neck", "head"),
            *_both(
                (
                    ("{l}ThighTwist", "{l}ThighBend", ("{l}Shin",), 0.5),
                    ("{l}ShldrTwist", "{l}ShldrBend", ("{l}ForearmBend",), 0.5),
                    ("{l}ForearmTwist", "{l}ForearmBend", ("{l}Hand",), 0.5),
                    ("{l}Metatarsals", "{l}Foot", ("{l}Toe",), 0.5),
                )
            ),
        ),
        clutter=("fingers", "face", "toes", "breasts"),
    ),
    Convention(
        "rigify",
        "Blender Rigify (deform bones)",
        "z",
        1.0,
        "XYZ",
        _RIGIFY,
        ("DEF-{Finger}.0{Seg}.{L}", ("thumb", "f_index", "f_middle", "f_ring", "f_pinky"), _ONE_TO_THREE),
        ("DEF-{word}.{L}", "DEF-{word}"),
        "root",
        inserts=(
            _between(_RIGIFY, "DEF-spine.002", "waist", "chest"),
            _between(_RIGIFY, "DEF-spine.005", "neck", "head"),
            *_both(
                (
                    ("DEF-thigh.{L}.001", "DEF-thigh.{L}", ("DEF-shin.{L}",), 0.5),
                    ("DEF-shin.{L}.001", "DEF-shin.{L}", ("DEF-foot.{L}",), 0.5),
                    ("DEF-upper_arm.{L}.001", "DEF-upper_arm.{L}", ("DEF-forearm.{L}",), 0.5),
                    ("DEF-forearm.{L}.001", "DEF-forearm.{L}", ("DEF-hand.{L}",), 0.5),
                )
            ),
        ),
        clutter=("fingers", "face", "breasts"),
    ),
    Convention(
        "humanik",
        "MotionBuilder HumanIK",
        "y",
        0.01,
        "ZXY",
        _HUMANIK,
        ("{Left}Hand{Finger}{Seg}", _FIVE, _ONE_TO_THREE),
        ("{Left}{Word}", "{Word}"),
        "Reference",
        placeholder_clean=True,
        rest="local_x",
        channels="all",
        inserts=(_between(_HUMANIK, "Spine1", "waist", "chest"), _between(_HUMANIK, "Neck1", "neck", "head")),
        leaves=_twists(_HUMANIK_S, "{Left}{bone}Roll", ("UpLeg", "Leg", "Arm", "ForeArm"), (0.5,)),
        clutter=("fingers",),
    ),
    Convention(
        "biped",
        "3ds Max Biped",
        "z",
        0.0254,
        "ZXY",
        _BIPED,
        # Fingers counted from 0 (the thumb), segments "", 1, 2: Finger2, Finger21, Finger22.
        ("Bip001 {L} Finger{Finger}{Seg}", ("0", "1", "2", "3", "4"), ("", "1", "2")),
        ("Bip001 {L} {Word}", "Bip001 {Word}"),
        "Bip001",
        placeholder_clean=True,
        # Biped's two quirks: the thighs hang from the first spine link, not the pelvis, and the
        # clavicles from the neck, not the chest.
        inserts=(
            (
                "Bip001 Spine",
                _BIPED["hips"],
                (_BIPED["waist"], _BIPED["left.hip_helper"], _BIPED["right.hip_helper"]),
                0.3,
            ),
            _between(_BIPED, "Bip001 Spine2", "waist", "chest"),
            ("Bip001 Neck", _BIPED["chest"], (_BIPED["neck"], _BIPED["left.collar"], _BIPED["right.collar"]), 1.0),
        ),
        leaves=(("Bip001 HeadNub", _BIPED["head"], "", 0.0, (0.0, 0.18, 0.0)),)
        + _both((("Bip001 {L} Toe0Nub", "Bip001 {L} Toe0", "", 0.0, (0.0, 0.0, 0.05)),)),
        follows=(("Bip001 Footsteps", "Bip001", ""),),
        clutter=("fingers",),
    ),
)
"""The twelve conventions, in the order the zoo cycles takes and messy units over them."""
