"""Retargeting math: exactness on known cases, canonical poses whatever the rig, and the SMPL -> rig -> SMPL round
trip."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from shapecast.body.skeletons import cmu_skeleton
from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS, smpl_skeleton
from shapecast.data.motion import Motion, RigMotion
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.align import rest_alignment, shortest_arc, up_axis_matrix
from shapecast.retarget.core import Retargeter, canonical_smpl_poses, globals_to_locals, locals_to_globals, retarget
from shapecast.retarget.joint_map import JointMap, builtin_map
from shapecast.retarget.report import quality_report

IDENTITY_MAP = JointMap("smpl", {n: n for n in SMPL_JOINT_NAMES})


def _geodesic(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angle (rad) between rotation matrices."""
    cos = ((a.transpose(-1, -2) @ b).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    return torch.arccos(cos.clamp(-1, 1))


def _random_poses(t: int, seed: int, scale: float = 0.6) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(t, 24, 3)) * scale).astype(np.float32)


def _canonical_poses(t: int, seed: int, scale: float = 0.6) -> np.ndarray:
    """Random SMPL poses in canonical form (hinged knees and elbows, the spine's bend shared evenly,
    no hand roll, leaf joints at rest)."""
    return canonical_smpl_poses(_random_poses(t, seed, scale))


def _smpl_rig(rotation: np.ndarray | None = None, up: str = "y", t: int = 6) -> tuple[RigMotion, np.ndarray]:
    """SMPL's own skeleton as a source rig (optionally with its world turned by ``rotation``)."""
    sk = smpl_skeleton()
    poses = _canonical_poses(t, 1)
    local = rotvec_to_rotmat(torch.as_tensor(poses, dtype=torch.float64))
    rng = np.random.default_rng(2)
    root = torch.as_tensor(rng.normal(size=(t, 3)) * 0.3, dtype=torch.float64)
    offsets = sk.offsets_m
    if rotation is not None:
        r = torch.as_tensor(rotation)
        local = local.clone()
        local[:, 0] = r @ local[:, 0] @ r.T
        local[:, 1:] = r @ local[:, 1:] @ r.T
        offsets = offsets @ rotation.T
        root = root @ r.T
    rig_sk = Skeleton("smpl-as-rig", sk.joint_names, sk.parents, offsets)
    return RigMotion(rig_sk, local, root, 30.0, up), poses


def test_shortest_arc_matches_scipy_alignment():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        r = shortest_arc(a, b)
        assert np.allclose(r @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
        # the smallest rotation: its angle equals the angle between the vectors
        angle = np.linalg.norm(Rotation.from_matrix(r).as_rotvec())
        assert angle == pytest.approx(
            np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)), abs=1e-9
        )
    flipped = shortest_arc(np.array([0, 1.0, 0]), np.array([0, -1.0, 0]))
    assert np.allclose(flipped @ [0, 1, 0], [0, -1, 0])


def test_up_axis_matrix_maps_up_to_y():
    for up, vec in (("y", [0, 1, 0]), ("z", [0, 0, 1]), ("-z", [0, 0, -1]), ("x", [1, 0, 0]), ("-y", [0, -1, 0])):
        m = up_axis_matrix(up)
        assert np.allclose(m @ vec, [0, 1, 0])
        assert np.allclose(m.T @ m, np.eye(3)) and np.linalg.det(m) == pytest.approx(1)


def test_globals_locals_inverse():
    local = rotvec_to_rotmat(torch.as_tensor(_random_poses(3, 5), dtype=torch.float64))
    back = globals_to_locals(locals_to_globals(local, SMPL_PARENTS), SMPL_PARENTS)
    assert torch.allclose(back, local, atol=1e-12)


def test_smpl_rig_to_smpl_is_exact():
    """SMPL's own skeleton as the source, its rest pose the reference: the alignment is the identity
    and canonical poses come back unchanged."""
    rig, poses = _smpl_rig()
    rt = Retargeter(rig.skeleton, IDENTITY_MAP, reference="rest")
    assert np.allclose(rt.rest_reference.trunk_align, np.eye(3), atol=1e-9)
    assert rt.scale == pytest.approx(1.0)
    out = rt(rig, fit_ground=False).motion
    err = _geodesic(
        rotvec_to_rotmat(torch.as_tensor(out.poses, dtype=torch.float64)),
        rotvec_to_rotmat(torch.as_tensor(poses, dtype=torch.float64)),
    )
    assert err.max() < 1e-5  # float32 storage of the poses
    assert np.allclose(out.trans, rig.root_position_m.numpy(), atol=1e-6)


def test_z_up_world_gives_the_same_smpl_motion():
    """The same motion recorded in a Z-up world (rest pose and motion turned 90 deg about x)."""
    rot = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # y -> z
    y_rig, _ = _smpl_rig()
    z_rig, _ = _smpl_rig(rot, up="z")
    a = Retargeter(y_rig.skeleton, IDENTITY_MAP)(y_rig, fit_ground=False).motion
    b = Retargeter(z_rig.skeleton, IDENTITY_MAP, up_axis=z_rig.up_axis)(z_rig, fit_ground=False).motion
    assert np.abs(a.poses - b.poses).max() < 1e-5
    assert np.abs(a.trans - b.trans).max() < 1e-6


def test_rig_with_a_turned_rest_pose_keeps_twist():
    """A rig whose rest pose faces -Z (turned 180 deg about Y) but whose world is SMPL's: the body
    frame alignment turns it back, so the converted SMPL pose equals the pose drawn in SMPL (by the
    rest reference) and SMPL's own skeleton's conversion of the same world motion (by the motion's)."""
    sk = smpl_skeleton()
    turn = Rotation.from_euler("y", 180, degrees=True).as_matrix()
    rig_sk = Skeleton("turned", sk.joint_names, sk.parents, sk.offsets_m @ turn.T)
    poses = _canonical_poses(4, 3, 0.4)
    smpl_local = rotvec_to_rotmat(torch.as_tensor(poses, dtype=torch.float64))
    t = torch.as_tensor(turn)
    # The turned rig performs the same world motion: G_rig = G_smpl @ turn^T (rest turned by turn).
    g = locals_to_globals(smpl_local, SMPL_PARENTS) @ t.T
    rig = RigMotion(rig_sk, globals_to_locals(g, sk.parents), torch.zeros(4, 3, dtype=torch.float64), 30.0)
    out = Retargeter(rig_sk, IDENTITY_MAP, reference="rest")(rig, fit_ground=False).motion
    err = _geodesic(rotvec_to_rotmat(torch.as_tensor(out.poses, dtype=torch.float64)), smpl_local)
    assert err.max() < 1e-5
    smpl_rig = RigMotion(sk, smpl_local, torch.zeros(4, 3, dtype=torch.float64), 30.0)
    a = Retargeter(rig_sk, IDENTITY_MAP)(rig, fit_ground=False).motion
    b = Retargeter(sk, IDENTITY_MAP)(smpl_rig, fit_ground=False).motion
    err = _geodesic(
        rotvec_to_rotmat(torch.as_tensor(a.poses, dtype=torch.float64)),
        rotvec_to_rotmat(torch.as_tensor(b.poses, dtype=torch.float64)),
    )
    assert err.max() < 1e-5


@pytest.mark.parametrize("map_name", ["cmu38", "cmu_bvh30b"])
def test_round_trip_smpl_rig_smpl_is_identity(map_name):
    """SMPL -> source rig -> SMPL returns the same rotations (within 1e-4 rad) and translation."""
    if map_name == "cmu38":
        skeleton = cmu_skeleton()
    else:  # SMPL's bones, 1.3 x longer, arms hanging down in the rest pose, under the 131 BVH names
        sk = smpl_skeleton()
        to_source = builtin_map(map_name).joints
        offsets = sk.offsets_m * 1.3
        for side, sign in (("left", -1), ("right", 1)):
            down = Rotation.from_euler("z", sign * 75, degrees=True).as_matrix()
            for joint in ("elbow", "wrist", "hand"):
                i = SMPL_JOINT_NAMES.index(f"{side}_{joint}")
                offsets[i] = down @ offsets[i]
        skeleton = Skeleton("b", tuple(to_source[n] for n in sk.joint_names), sk.parents, offsets)
    jm = builtin_map(map_name)
    rt = Retargeter(skeleton, jm, reference="rest")  # to_rig inverts the conversion by the rest reference
    poses = _canonical_poses(8, 4, 0.5)
    trans = np.random.default_rng(9).normal(size=(8, 3)).astype(np.float32)
    motion = Motion(poses=poses, trans=trans, fps=30.0)
    rig = rt.to_rig(motion)
    back = rt(rig, fit_ground=False).motion
    err = _geodesic(
        rotvec_to_rotmat(torch.as_tensor(back.poses, dtype=torch.float64)),
        rotvec_to_rotmat(torch.as_tensor(poses, dtype=torch.float64)),
    )
    assert err.max() < 1e-4
    assert np.abs(back.trans - trans).max() < 1e-5


def test_limb_directions_match_on_random_cmu_motion():
    rt = Retargeter(cmu_skeleton(), builtin_map("cmu38"), reference="rest")
    rig = rt.to_rig(Motion(poses=_random_poses(20, 7, 0.5), fps=30.0))
    report = quality_report(rig, rt(rig))
    assert report["limb_mean_deg"] < 1e-3 and report["limb_p99_deg"] < 1e-3
    assert report["torso_mean_deg"] < 40
    limbs = {b["bone"] for b in report["bones"] if b["group"] == "limb"}
    assert {"left_hip->left_knee", "right_elbow->right_wrist", "left_ankle->left_foot"} <= limbs


def test_leg_scale_and_planted_feet_stay_planted():
    """A source rig twice SMPL's size walking in place: SMPL translation is scaled by 1/2."""
    sk = smpl_skeleton()
    big = Skeleton("big", sk.joint_names, sk.parents, sk.offsets_m * 2.0)
    rt = Retargeter(big, IDENTITY_MAP, reference="rest")
    assert rt.scale == pytest.approx(0.5)
    rig, _ = _smpl_rig()
    rig = RigMotion(big, rig.local_rotmats, rig.root_position_m * 2.0, 30.0)
    out = rt(rig, fit_ground=False).motion
    assert np.allclose(out.trans, rig.root_position_m.numpy() / 2.0, atol=1e-6)


def test_rest_alignment_unmapped_joint_inherits_parent():
    sk = smpl_skeleton()
    idx = list(range(24))
    idx[6] = None  # spine2 unmapped
    align = rest_alignment(sk.rest_positions_m(), sk.rest_positions_m(), idx)
    assert np.allclose(align[6], align[3])


def test_retarget_picks_the_shipped_map_and_runs_on_cuda_style_device_free_inputs():
    rt = Retargeter(cmu_skeleton(), builtin_map("cmu38"))
    rig = rt.to_rig(Motion(poses=_random_poses(3, 8, 0.3), fps=120.0))
    rig_out, result = retarget(rig)
    assert result.retargeter.joint_map.name in ("cmu38", "cmu_asf")
    assert result.motion.poses.shape == (3, 24, 3) and result.motion.fps == 120.0


def test_ground_lift_covers_every_dip_and_is_smooth():
    from shapecast.retarget.contact import ground_lift_m

    t = torch.arange(600, dtype=torch.float64) / 120.0
    sole = 0.02 * torch.sin(2 * np.pi * 1.3 * t) - 0.005 + 0.03 * torch.exp(-(((t - 2.5) / 0.05) ** 2)) * -1
    lift = ground_lift_m(sole, 120.0)
    assert torch.all(lift >= (-sole).clamp(min=0) - 1e-12)  # never leaves a frame below the floor
    assert float(lift.max()) < float((-sole).max()) + 1e-9  # and lifts no more than the deepest dip
    assert float(lift.diff().abs().max()) < 0.01  # no jumps (< 1 cm per frame at 120 Hz)
    assert torch.all(ground_lift_m(sole.abs() + 0.01, 120.0) == 0)


def test_planted_mask_low_and_still():
    from shapecast.retarget.contact import planted_mask

    t = torch.arange(240, dtype=torch.float64) / 120.0
    x = torch.where(t < 1.0, torch.zeros_like(t), (t - 1.0) * 1.5)  # still for 1 s, then 1.5 m/s
    y = torch.where(t < 1.0, torch.full_like(t, 0.02), 0.02 + 0.2 * (t - 1.0))  # low, then rising
    pos = torch.stack([x, y, torch.zeros_like(t)], -1)[:, None]
    planted = planted_mask(pos, 120.0)[:, 0]
    assert planted[5:115].all() and not planted[130:].any()


def test_fit_betas_recovers_bone_lengths_of_a_shaped_smpl_rig():
    from shapecast.body.smpl import smpl_rest_joints_m
    from shapecast.retarget.shape import FIT_BONES, fit_betas

    true = np.array([1.5, -1.0, 0.5, 0, 0, 0, 0, 0, 0, 0], np.float32)
    fitted = fit_betas(smpl_skeleton(true), IDENTITY_MAP)
    a = smpl_rest_joints_m(torch.as_tensor(true, dtype=torch.float64))
    b = smpl_rest_joints_m(torch.as_tensor(fitted, dtype=torch.float64))
    err = max(abs(float((a[i] - a[j]).norm() - (b[i] - b[j]).norm())) for i, j in FIT_BONES)
    assert err < 0.015
    assert abs(fitted[0] - true[0]) < 0.6  # the height coefficient is found


def test_retarget_with_fitted_betas_scales_legs_about_one():
    sk = smpl_skeleton(np.array([2.0] + [0] * 9, np.float32))
    rig = RigMotion(
        sk, torch.eye(3, dtype=torch.float64).repeat(4, 24, 1, 1), torch.zeros(4, 3, dtype=torch.float64), 30.0
    )
    _, zero = retarget(rig, IDENTITY_MAP)
    _, fit = retarget(rig, IDENTITY_MAP, betas="fit")
    assert zero.retargeter.scale < 0.95 and abs(fit.retargeter.scale - 1) < 0.02
    assert fit.motion.betas[0] > 1.0
    with pytest.raises(Exception, match="fit"):
        retarget(rig, IDENTITY_MAP, betas="tall")


def _rig_with_other_rest_and_roll(seed: int) -> tuple[Skeleton, dict[int, np.ndarray]]:
    """SMPL's skeleton with every limb bone rolled about itself by a random angle and the arms
    hanging down / legs splayed at rest (as other rigs have them); the trunk stands as SMPL's.
    Returns the skeleton and, per joint, the rotation Q that turned its children's rest offsets."""
    sk = smpl_skeleton()
    rng = np.random.default_rng(seed)
    offsets = sk.offsets_m.copy()
    turns: dict[int, np.ndarray] = {}
    for k in range(24):
        kids = [c for c, p in enumerate(SMPL_PARENTS) if p == k]
        if len(kids) != 1 or k in (3, 6, 12):  # trunk segments keep their upright rest
            continue
        name = SMPL_JOINT_NAMES[k]
        side = 1.0 if name.startswith("left") else -1.0
        rest_turn = np.eye(3)
        if "shoulder" in name:
            rest_turn = Rotation.from_euler("z", -side * 70, degrees=True).as_matrix()
        elif name.endswith("_hip"):
            rest_turn = Rotation.from_euler("z", side * 15, degrees=True).as_matrix()
        axis = offsets[kids[0]] / np.linalg.norm(offsets[kids[0]])
        roll = Rotation.from_rotvec(axis * rng.uniform(-np.pi, np.pi)).as_matrix()
        turns[k] = rest_turn @ roll
    # Turn each chain's rest from the top down so lower turns act on already-turned offsets.
    world = [np.eye(3)] * 24
    for k in range(24):
        p = SMPL_PARENTS[k]
        world[k] = world[p] @ turns.get(p, np.eye(3)) if p >= 0 else np.eye(3)
        offsets[k] = world[k] @ sk.offsets_m[k] if p >= 0 else sk.offsets_m[k]
    return Skeleton("rolled", sk.joint_names, sk.parents, offsets), {k: world[k] for k in range(24)}


def test_same_body_through_rigs_with_other_bone_roll_and_rest_pose():
    """The same world motion (same joint positions every frame) performed by SMPL's skeleton and by
    a rig with rolled bones and another rest pose gives the same SMPL pose: the canonical pose
    depends on the body, not on the rig."""
    sk = smpl_skeleton()
    other, world = _rig_with_other_rest_and_roll(5)
    poses = _random_poses(12, 6, 0.6)
    g_a = locals_to_globals(rotvec_to_rotmat(torch.as_tensor(poses, dtype=torch.float64)), SMPL_PARENTS)
    # G_B[j] @ rest_B[c] = G_A[j] @ rest_A[c] for every child c: G_B[j] = G_A[j] @ W[c]^T,
    # W the rest turn of j's children.
    turn_of_children = torch.stack(
        [
            torch.as_tensor(world[c])
            for c in [next((c for c, p in enumerate(SMPL_PARENTS) if p == k), k) for k in range(24)]
        ]
    )
    g_b = g_a @ turn_of_children.transpose(-1, -2)
    root = torch.as_tensor(np.random.default_rng(7).normal(size=(12, 3)) * 0.2)
    rig_a = RigMotion(sk, globals_to_locals(g_a, SMPL_PARENTS), root, 30.0)
    rig_b = RigMotion(other, globals_to_locals(g_b, SMPL_PARENTS), root, 30.0)
    _, pa = rig_a.forward()
    _, pb = rig_b.forward()
    assert torch.allclose(pa, pb, atol=1e-9)  # the construction: one body, two rigs
    a = Retargeter(sk, IDENTITY_MAP)(rig_a, fit_ground=False).motion
    b = Retargeter(other, IDENTITY_MAP)(rig_b, fit_ground=False).motion
    err = _geodesic(
        rotvec_to_rotmat(torch.as_tensor(a.poses, dtype=torch.float64)),
        rotvec_to_rotmat(torch.as_tensor(b.poses, dtype=torch.float64)),
    )
    assert err.max() < 1e-4
    assert np.abs(a.trans - b.trans).max() < 1e-5


@pytest.mark.parametrize("rig", ["cmu38", "rolled"])
def test_a_neutral_stance_has_a_straight_spine_and_the_source_trunk(rig):
    """A rig standing in its rest pose converts to an upright pelvis and a straight SMPL spine and
    neck (as real SMPL fits of a standing person have them), by the motion's reference (its standing
    frames stand upright) as by the rest's."""
    skeleton, jm = (
        (cmu_skeleton(), builtin_map("cmu38"))
        if rig == "cmu38"
        else (_rig_with_other_rest_and_roll(1)[0], IDENTITY_MAP)
    )
    n = skeleton.num_joints
    rest = RigMotion(
        skeleton,
        torch.eye(3, dtype=torch.float64).expand(3, n, 3, 3).clone(),
        torch.zeros(3, 3, dtype=torch.float64),
        30.0,
    )
    trunk = [SMPL_JOINT_NAMES.index(j) for j in ("spine1", "spine2", "spine3", "neck", "head")]
    for reference in ("rest", "motion"):
        poses = Retargeter(skeleton, jm, reference=reference)(rest, fit_ground=False).motion.poses
        assert np.abs(poses[:, 0, [0, 2]]).max() < 1e-5  # upright: the pelvis only turns to the rig's facing
        assert np.abs(poses[:, trunk[3:]]).max() < 1e-5
        # By the motion's reference the chest faces where the shoulders do: the CMU rig's stand 1.7
        # degrees turned against its hips, a twist shared by three joints.
        twist = 0.011 if rig == "cmu38" and reference == "motion" else 1e-5
        assert np.abs(poses[:, trunk[:3]]).max() < twist
