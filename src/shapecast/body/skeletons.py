"""Built-in fixed skeletons: Human3.6M-32 and CMU-38 of the exponential-map benchmark files.

Both are written in the row-vector convention in their files; the text readers convert the
rotations with ``rowvec_local_rotmats`` so that these skeletons use shapecast's column-vector FK.
Rest pose of both: Y up, facing +Z, the subject's left side on +X (as SMPL).

``skeleton_by_name`` returns any built-in skeleton by its store name (``h36m32``, ``cmu38``,
``smpl24`` (neutral shape), and the joint subsets of the joint-position representations:
``h36m22``, ``cmu25``; ``h36m16``, ``cmu16`` of the stochastic protocol).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from shapecast.geometry.skeleton import Skeleton

__all__ = [
    "h36m_skeleton",
    "cmu_skeleton",
    "h36m22_skeleton",
    "cmu25_skeleton",
    "h36m16_skeleton",
    "cmu16_skeleton",
    "skeleton_by_name",
    "CMU_UNIT_M",
    "H36M_UNIT_M",
    "H36M_MAO_PREDICTED",
    "CMU_MAO_PREDICTED",
    "H36M_DLOW_JOINTS",
    "CMU_DLOW_JOINTS",
]

H36M_UNIT_M = 1e-3
"""The H3.6M files give translation and offsets in millimetres."""

CMU_UNIT_M = 0.0254 / 0.45
"""One CMU ASF length unit (1/0.45 inch = 0.05644 m): the CMU text files' root position unit."""

# Human3.6M exponential-map skeleton (Martinez et al. 2017 and later papers), offsets in mm.
# "Site" end effectors are named after their parent.
_H36M_NAMES = (
    "Hips", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "RightToeBase_site",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftToeBase_site",
    "Spine", "Spine1", "Neck", "Head", "Head_site",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandThumb", "LeftHandThumb_site",
    "L_Wrist_End", "L_Wrist_End_site",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandThumb", "RightHandThumb_site",
    "R_Wrist_End", "R_Wrist_End_site",
)  # fmt: skip
_H36M_PARENTS = (
    -1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 12, 16, 17, 18, 19, 20, 19, 22,
    12, 24, 25, 26, 27, 28, 27, 30,
)  # fmt: skip
_H36M_OFFSETS_MM = (
    (0, 0, 0), (-132.948591, 0, 0), (0, -442.894612, 0), (0, -454.206447, 0), (0, 0, 162.767078),
    (0, 0, 74.999437), (132.948826, 0, 0), (0, -442.894413, 0), (0, -454.20659, 0),
    (0, 0, 162.767426), (0, 0, 74.999948), (0, 0.1, 0), (0, 233.383263, 0), (0, 257.077681, 0),
    (0, 121.134938, 0), (0, 115.002227, 0), (0, 257.077681, 0), (0, 151.034226, 0),
    (0, 278.882773, 0), (0, 251.733451, 0), (0, 0, 0), (0, 0, 99.999627), (0, 100.000188, 0),
    (0, 0, 0), (0, 257.077681, 0), (0, 151.031437, 0), (0, 278.892924, 0), (0, 251.72868, 0),
    (0, 0, 0), (0, 0, 99.999888), (0, 137.499922, 0), (0, 0, 0),
)  # fmt: skip
# The joints the Mao et al. 3D protocol predicts, those it copies from a twin, and those it keeps.
H36M_MAO_PREDICTED = (2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 21, 22, 25, 26, 27, 29, 30)
H36M_MAO_DUPLICATES = {16: 13, 20: 19, 23: 22, 24: 13, 28: 27, 31: 30}
H36M_MAO_CONSTANT = (0, 1, 6, 11)

# CMU skeleton of the Li et al. 2018 text files, offsets in ASF length units. Names follow the
# CMU ASF bone whose rotation each joint carries (joint i sits at the start of that bone); "_end"
# joints are end effectors. The "l" chains are the subject's left: at rest they lie on +X while
# the toes point +Z (forward), exactly as the lhipjoint/lclavicle directions in the CMU ASF files.
_CMU_NAMES = (
    "root", "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes", "ltoes_end",
    "rhipjoint", "rfemur", "rtibia", "rfoot", "rtoes", "rtoes_end",
    "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head", "head_end",
    "lclavicle", "lhumerus", "lradius", "lwrist", "lhand", "lfingers", "lfingers_end", "lthumb", "lthumb_end",
    "rclavicle", "rhumerus", "rradius", "rwrist", "rhand", "rfingers", "rfingers_end", "rthumb", "rthumb_end",
)  # fmt: skip
_CMU_PARENTS = (
    -1, 0, 1, 2, 3, 4, 5, 0, 7, 8, 9, 10, 11, 0, 13, 14, 15, 16, 17, 18, 15, 20, 21, 22, 23, 24,
    25, 23, 27, 15, 29, 30, 31, 32, 33, 34, 32, 36,
)  # fmt: skip
_CMU_OFFSETS_UNITS = (
    (0, 0, 0), (0, 0, 0), (1.65674, -1.80282, 0.62477), (2.5972, -7.13576, 0), (2.49236, -6.8477, 0),
    (0.19704, -0.54136, 2.14581), (0, 0, 1.11249), (0, 0, 0), (-1.6107, -1.80282, 0.62476),
    (-2.59502, -7.12977, 0), (-2.4678, -6.78024, 0), (-0.23024, -0.63258, 2.13368), (0, 0, 1.11569),
    (0, 0, 0), (0.01961, 2.0545, -0.14112), (0.01021, 2.06436, -0.05921), (0, 0, 0),
    (0.00713, 1.56711, 0.14968), (0.03429, 1.56041, -0.10006), (0.01305, 1.6256, -0.05265), (0, 0, 0),
    (3.54205, 0.90436, -0.17364), (4.86513, 0, 0), (3.35554, 0, 0), (0, 0, 0), (0.66117, 0, 0),
    (0.53306, 0, 0), (0, 0, 0), (0.5412, 0, 0.5412), (0, 0, 0), (-3.49802, 0.75994, -0.32616),
    (-5.02649, 0, 0), (-3.36431, 0, 0), (0, 0, 0), (-0.73041, 0, 0), (-0.58887, 0, 0), (0, 0, 0),
    (-0.59786, 0, 0.59786),
)  # fmt: skip
# The 25 joints Mao et al.'s CMU 3D code predicts and scores: all but the root, the hip joints and
# lowerback (fixed once the global rotation is zeroed) and the joints at their parent's position
# (lowerneck, clavicles, hands, thumbs).
CMU_MAO_PREDICTED = (3, 4, 5, 6, 9, 10, 11, 12, 14, 15, 17, 18, 19, 21, 22, 23, 25, 26, 28, 30, 31, 32, 34, 35, 37)


# The 16 joints of the stochastic protocol (DLow, GSPS, BeLFusion, HumanMAC): of H3.6M-32 they keep
# 17 (the root and these; DLow's ``removed_joints`` are the other 15) and score the 16 relative to
# the root. CMU-38's 16 that stand for the same body points: hips (femur), knees (tibia), ankles
# (foot), thorax, upper neck, head, head end, shoulders (humerus), elbows (radius), wrists.
H36M_DLOW_JOINTS = (1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
CMU_DLOW_JOINTS = (2, 3, 4, 8, 9, 10, 15, 17, 18, 19, 21, 22, 23, 30, 31, 32)


@cache
def h36m_skeleton() -> Skeleton:
    """The 32-joint Human3.6M exponential-map skeleton (offsets stored in metres)."""
    offsets = np.asarray(_H36M_OFFSETS_MM, np.float64) * H36M_UNIT_M
    return Skeleton(
        "h36m32",
        _H36M_NAMES,
        _H36M_PARENTS,
        offsets,
        meta={
            "file_unit_m": H36M_UNIT_M,
            "mao_predicted": H36M_MAO_PREDICTED,
            "mao_duplicates": H36M_MAO_DUPLICATES,
            "mao_constant": H36M_MAO_CONSTANT,
        },
    )


@cache
def cmu_skeleton() -> Skeleton:
    """The 38-joint CMU skeleton of the Li et al. 2018 exponential-map files (offsets in metres)."""
    offsets = np.asarray(_CMU_OFFSETS_UNITS, np.float64) * CMU_UNIT_M
    return Skeleton("cmu38", _CMU_NAMES, _CMU_PARENTS, offsets, meta={"file_unit_m": CMU_UNIT_M})


@cache
def h36m22_skeleton() -> Skeleton:
    """The 22 joints of H3.6M-32 that the 3D protocols predict (``H36M_MAO_PREDICTED``), parents
    the nearest kept ancestors: three trees (legs, and spine with arms), as joint-position stores
    hold them."""
    return h36m_skeleton().subset(H36M_MAO_PREDICTED, "h36m22")


@cache
def cmu25_skeleton() -> Skeleton:
    """The 25 joints of CMU-38 of Mao et al.'s CMU 3D code (``CMU_MAO_PREDICTED``), likewise."""
    return cmu_skeleton().subset(CMU_MAO_PREDICTED, "cmu25")


@cache
def h36m16_skeleton() -> Skeleton:
    """The 16 joints of H3.6M-32 the stochastic protocol scores (``H36M_DLOW_JOINTS``)."""
    return h36m_skeleton().subset(H36M_DLOW_JOINTS, "h36m16")


@cache
def cmu16_skeleton() -> Skeleton:
    """The 16 joints of CMU-38 of this project's CMU variant of that protocol (``CMU_DLOW_JOINTS``)."""
    return cmu_skeleton().subset(CMU_DLOW_JOINTS, "cmu16")


def skeleton_by_name(name: str) -> Skeleton:
    """``h36m32``, ``cmu38``, ``h36m22``, ``cmu25``, ``h36m16``, ``cmu16`` or ``smpl24`` (the default
    neutral SMPL shape) -> Skeleton."""
    fixed = {
        "h36m32": h36m_skeleton, "cmu38": cmu_skeleton, "h36m22": h36m22_skeleton, "cmu25": cmu25_skeleton,
        "h36m16": h36m16_skeleton, "cmu16": cmu16_skeleton,
    }  # fmt: skip
    if name in fixed:
        return fixed[name]()
    if name == "smpl24":
        from shapecast.body.smpl import smpl_skeleton

        return smpl_skeleton()
    raise KeyError(f"unknown skeleton {name!r}; known: {', '.join(fixed)}, smpl24")
