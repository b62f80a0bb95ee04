"""Quality report of one conversion: bone directions, foot skating and ground contact.

- Bones: for every SMPL bone (parent -> child) whose two joints are mapped, the angle between its
  direction in the converted SMPL body (FK on the SMPL skeleton of the motion's betas) and the
  direction between the two mapped source joints (FK on the source skeleton); mean and 99th
  percentile over frames. Limbs (thigh, shin, foot, clavicle, upper arm, forearm, hand) match
  almost exactly when the map is right; the torso and neck bones show the real compromise.
- Skating: on the frames where a source foot joint is planted (low and nearly still), its
  horizontal speed in the source and the matching SMPL joint's in the converted body (cm/s). The
  converted body is the source scaled by the leg-length ratio, so its feet slide that much faster
  for the same motion: the target compares with the source speed times that ratio.
- Body, per frame (what the gate, ``retarget.gate``, reads): the head's height above the lowest
  foot joint as a fraction of the body's length from ankle to head along its bones (about 0.95
  standing, less bent over: proportions of the two bodies do not enter), converted against
  the source's; the trunk's line of the converted body against the source's, and each one's inclination
  from the vertical; the root path (the hip centre, horizontally) against the source's at SMPL size.
  The trunk's line runs from the hip centre to the shoulders' midpoint (``reference.trunk_line``).
- Ground: the lowest sole height over the clip (negative = below the floor y = 0) and the head's
  height above the floor, source and converted. SMPL's soles are the rest mesh's sole points,
  carried rigidly by the ankle (heel) and foot (toes) joints; the source rig has no mesh, so its
  sole height is a foot joint's height minus that joint's median height when planted. The
  conversion lifts the body where its soles would dip below the floor; the report gives the lift
  (max, mean) and the penetration there would have been without it.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS
from shapecast.data.motion import RigMotion
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.retarget.contact import FOOT_JOINTS, horizontal_speed_m_s, lowest_sole_m, planted_mask
from shapecast.retarget.core import Retargeted, Retargeter, chain_length_m
from shapecast.retarget.reference import trunk_line

__all__ = ["quality_report", "LIMB_JOINTS", "SUMMARY_KEYS", "TARGETS", "check_targets"]

# A bone is named by its child joint; these children end limb bones, every other bone is torso/neck.
LIMB_JOINTS = frozenset(
    SMPL_JOINT_NAMES.index(f"{side}_{part}")
    for side in ("left", "right")
    for part in ("knee", "ankle", "foot", "shoulder", "elbow", "wrist", "hand")
)
SUMMARY_KEYS = (
    "limb_mean_deg",
    "limb_p99_deg",
    "torso_mean_deg",
    "torso_moving_deg",
    "skate_source_cm_s",
    "skate_converted_cm_s",
    "penetration_cm",
    "trunk_diff_deg",
    "head_height_diff",
    "root_path_cm",
)
TARGETS = (
    "limbs mean <= 2 deg, p99 <= 5 deg; torso moving <= 10 deg; converted skating <= 1.2 x source + 1 cm/s; "
    "penetration <= 2 cm"
)
_MIN_BONE_M = 1e-3


def _angles_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3), (..., 3) -> (...) angle between the vectors in degrees (atan2: exact near 0)."""
    return torch.rad2deg(torch.atan2(torch.linalg.cross(a, b).norm(dim=-1), (a * b).sum(-1)))


def fk_positions(rig: RigMotion, result: Retargeted) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Source joints (T, J, 3) in SMPL axes, converted SMPL global rotations and joints."""
    rt = result.retargeter
    _, src_p = rt.source_fk(rig)
    local = rotvec_to_rotmat(torch.as_tensor(result.motion.poses, dtype=torch.float64))
    smpl_g, smpl_p = rt.smpl_fk(local, torch.as_tensor(result.motion.trans, dtype=torch.float64))
    return src_p, smpl_g, smpl_p


def _reference_pose(rig: RigMotion, result: Retargeted, src_p, smpl_g, smpl_p):
    """Source joints, converted SMPL rotations and joints at the conversion's reference: the middle
    reference frame of the clip, or the rig's rest pose converted with the same reference."""
    if result.reference is None or result.reference.kind == "rest":
        n = rig.skeleton.num_joints
        rest = RigMotion(
            rig.skeleton,
            torch.eye(3, dtype=torch.float64).expand(1, n, 3, 3),
            torch.zeros(1, 3, dtype=torch.float64),
            rig.fps,
            rig.up_axis,
        )
        return fk_positions(rest, result.retargeter(rest, fit_ground=False, reference=result.reference))
    t = [result.reference.middle_frame]
    return src_p[t], smpl_g[t], smpl_p[t]


def _head_heights(p: torch.Tensor, skeleton, idx: list[int]) -> torch.Tensor:
    """(T, J, 3) joints -> (T,) the head's height above the lowest foot joint over the ankle -> head
    length along the bones (both legs' mean)."""
    feet = [idx[k] for k in FOOT_JOINTS if idx[k] is not None]
    head = idx[SMPL_JOINT_NAMES.index("head")]
    length = np.mean(
        [chain_length_m(skeleton, idx[SMPL_JOINT_NAMES.index(a)], head) for a in ("left_ankle", "right_ankle")]
    )
    return (p[:, head, 1] - p[:, feet, 1].amin(-1)) / max(float(length), 1e-6)


def body_figures(src_p: torch.Tensor, smpl_p: torch.Tensor, rt: Retargeter) -> dict:
    """The converted body against the source's, per frame, as medians over the frames (see the
    module docstring). src_p: (T, J, 3) source joints, smpl_p: (T, 24, 3) SMPL's, SMPL axes (Y up)."""
    idx, scale = rt.idx, rt.scale
    up = torch.tensor([0.0, 1.0, 0.0], dtype=src_p.dtype)
    src_trunk, smpl_trunk = trunk_line(src_p, idx), trunk_line(smpl_p, list(range(24)))
    trunk = _angles_deg(src_trunk, smpl_trunk)
    head = SMPL_JOINT_NAMES.index("head")
    out = {
        "trunk_diff_deg": float(trunk.median()),
        "trunk_diff_p90_deg": float(torch.quantile(trunk, 0.9)),
        "trunk_inclination_source_deg": float(_angles_deg(src_trunk, up.expand_as(src_trunk)).median()),
        "trunk_inclination_converted_deg": float(_angles_deg(smpl_trunk, up.expand_as(smpl_trunk)).median()),
        "head_height_diff": math.nan,
        "head_height_ratio": math.nan,
    }
    if idx[head] is not None:
        smpl_idx = [k if idx[k] is not None else None for k in range(24)]
        ratio = _head_heights(smpl_p, rt.smpl_skeleton, smpl_idx) / _head_heights(
            src_p, rt.source_skeleton, idx
        ).clamp_min(1e-6)
        out["head_height_ratio"] = float(ratio.median())
        out["head_height_diff"] = float((ratio - 1).abs().median())
    hips = [SMPL_JOINT_NAMES.index(n) for n in ("left_hip", "right_hip")]
    path = scale * src_p[:, [idx[k] for k in hips]].mean(1) - smpl_p[:, hips].mean(1)
    out["root_path_cm"] = 100 * float(path[:, [0, 2]].norm(dim=-1).max())
    return out


def quality_report(rig: RigMotion, result: Retargeted) -> dict:
    """The report of converting ``rig`` into ``result`` (both at the source frame rate).

    Each bone also gets ``reference_deg``, its angle at the conversion's reference (a standing frame
    of the clip, see ``retarget.reference``): the part of the error that is fixed rig geometry (e.g.
    a rig whose root sits below its hip joints), and ``moving_deg``, how far the source bone turns
    away from its place there, seen from the SMPL joint carrying it."""
    rt = result.retargeter
    motion = result.motion
    src_p, smpl_g, smpl_p = fk_positions(rig, result)
    rest_src_p, rest_smpl_g, rest_smpl_p = _reference_pose(rig, result, src_p, smpl_g, smpl_p)
    idx = rt.idx

    bones, limb, torso, torso_moving = [], [], [], []
    for k, parent in enumerate(SMPL_PARENTS):
        if parent < 0 or idx[k] is None or idx[parent] is None:
            continue
        ref = rest_src_p[0]
        if (
            min(
                float((ref[idx[k]] - ref[idx[parent]]).norm()),
                np.linalg.norm(rt.smpl_rest_m[k] - rt.smpl_rest_m[parent]),
            )
            < _MIN_BONE_M
        ):
            continue  # a zero-length bone in either rig has no direction
        src_bone = src_p[:, idx[k]] - src_p[:, idx[parent]]
        rest_src_bone = rest_src_p[0, idx[k]] - rest_src_p[0, idx[parent]]
        ang = _angles_deg(smpl_p[:, k] - smpl_p[:, parent], src_bone)
        rest = _angles_deg(rest_smpl_p[0, k] - rest_smpl_p[0, parent], rest_src_bone)
        # The source bone's turn away from its place at the reference, seen from the SMPL joint carrying
        # it: the motion the SMPL body does not follow (0 for a rigidly followed bone, whatever the rig's geometry).
        moving = _angles_deg(
            (smpl_g[:, parent].transpose(-1, -2) @ src_bone[..., None])[..., 0],
            (rest_smpl_g[0, parent].T @ rest_src_bone).expand_as(src_bone),
        )
        group = "limb" if k in LIMB_JOINTS else "torso"
        (limb if group == "limb" else torso).append(ang)
        if group == "torso":
            torso_moving.append(moving)
        bones.append(
            {
                "bone": f"{SMPL_JOINT_NAMES[parent]}->{SMPL_JOINT_NAMES[k]}",
                "source": f"{rig.skeleton.joint_names[idx[parent]]}->{rig.skeleton.joint_names[idx[k]]}",
                "group": group,
                "mean_deg": float(ang.mean()),
                "p99_deg": float(torch.quantile(ang, 0.99)),
                "reference_deg": float(rest),
                "moving_deg": float(moving.mean()),
            }
        )

    feet = [
        (FOOT_JOINTS[i], idx[FOOT_JOINTS[i]], i) for i in range(len(FOOT_JOINTS)) if idx[FOOT_JOINTS[i]] is not None
    ]
    src_feet = src_p[:, [s for _, s, _ in feet]]
    smpl_feet = smpl_p[:, [k for k, _, _ in feet]]
    planted = planted_mask(src_feet, rig.fps)
    src_speed = horizontal_speed_m_s(src_feet, rig.fps)
    smpl_speed = horizontal_speed_m_s(smpl_feet, rig.fps)
    has_plant = bool(planted.any())

    src_sole = torch.stack(
        [
            src_feet[planted[:, f], f, 1].median() if planted[:, f].any() else src_feet[:, f, 1].min()
            for f in range(len(feet))
        ]
    )
    src_lowest = (src_feet[..., 1] - src_sole).min()
    smpl_lowest_t = lowest_sole_m(smpl_g, smpl_p, motion.betas).min(dim=-1).values
    smpl_lowest = smpl_lowest_t.min()
    head = SMPL_JOINT_NAMES.index("head")
    head_src = float(src_p[:, idx[head], 1].median()) if idx[head] is not None else math.nan

    def pooled(vals: list[torch.Tensor], q: float | None = None) -> float:
        if not vals:
            return math.nan
        allv = torch.cat(vals)
        return float(allv.mean() if q is None else torch.quantile(allv, q))

    return {
        "source": rig.source,
        "joint_map": rt.joint_map.name,
        "frames": rig.num_frames,
        "fps": rig.fps,
        "betas": "zero" if not np.any(motion.betas) else [float(b) for b in motion.betas],
        "leg_scale": rt.scale,
        "reference": result.reference.describe() if result.reference is not None else "",
        "ground_offset_cm": 100 * result.ground_offset_m,
        "ground_lift_max_cm": 100 * float(result.lift_m.max()) if result.lift_m is not None else 0.0,
        "ground_lift_mean_cm": 100 * float(result.lift_m.mean()) if result.lift_m is not None else 0.0,
        "penetration_before_lift_cm": 100
        * max(0.0, -float(smpl_lowest_t.min() if result.lift_m is None else (smpl_lowest_t - result.lift_m).min())),
        "limb_mean_deg": pooled(limb),
        "limb_p99_deg": pooled(limb, 0.99),
        "torso_mean_deg": pooled(torso),
        "torso_p99_deg": pooled(torso, 0.99),
        "torso_moving_deg": pooled(torso_moving),
        "planted_fraction": float(planted.float().mean()),
        "skate_source_cm_s": 100 * float(src_speed[planted].mean()) if has_plant else math.nan,
        "skate_source_at_smpl_size_cm_s": 100 * rt.scale * float(src_speed[planted].mean()) if has_plant else math.nan,
        "skate_converted_cm_s": 100 * float(smpl_speed[planted].mean()) if has_plant else math.nan,
        "lowest_sole_source_cm": 100 * float(src_lowest),
        "lowest_sole_converted_cm": 100 * float(smpl_lowest),
        "penetration_source_cm": 100 * max(0.0, -float(src_lowest)),
        "penetration_cm": 100 * max(0.0, -float(smpl_lowest)),
        "head_height_source_m": head_src,
        "head_height_converted_m": float(smpl_p[:, head, 1].median()),
        **body_figures(src_p, smpl_p, rt),
        "bones": bones,
    }


def check_targets(report: dict) -> list[str]:
    """The quality targets (``TARGETS``) this report misses, one line each (empty: all met)."""
    misses = []
    if not report["limb_mean_deg"] <= 2:
        misses.append(f"limb mean {report['limb_mean_deg']:.2f} deg > 2")
    if not report["limb_p99_deg"] <= 5:
        misses.append(f"limb p99 {report['limb_p99_deg']:.2f} deg > 5")
    # The torso's absolute error is mostly where each rig puts its spine, hip and collar joints (SMPL's
    # spine stays straight in a neutral stance); what must follow is the torso's motion.
    if not report["torso_moving_deg"] <= 10:
        misses.append(f"torso moving {report['torso_moving_deg']:.2f} deg > 10")
    # A body scaled up by the leg ratio slides its feet faster by that ratio: compare at SMPL size.
    source_skate = report["skate_source_at_smpl_size_cm_s"]
    if not report["skate_converted_cm_s"] <= 1.2 * source_skate + 1:
        misses.append(
            f"skating {report['skate_converted_cm_s']:.2f} cm/s > 1.2 x {source_skate:.2f} (source at SMPL size) + 1"
        )
    if not report["penetration_cm"] <= 2:
        misses.append(f"penetration {report['penetration_cm']:.2f} cm > 2")
    return misses
