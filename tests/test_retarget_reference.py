"""The trunk's reference from the motion (``shapecast.retarget.reference``): a rig's rest pose, joint
orients and bone rolls do not reach the SMPL pose; the reference frames are standing frames; the
trunk on them is where the joint positions put it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS, smpl_skeleton
from shapecast.data.motion import RigMotion
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.core import Retargeter, globals_to_locals, locals_to_globals, retarget
from shapecast.retarget.joint_map import JointMap
from shapecast.retarget.sources import read_rig

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared data not present")
IDENTITY_MAP = JointMap("smpl", {n: n for n in SMPL_JOINT_NAMES})


def reframed(rig: RigMotion, seed: int, along_x: bool = True) -> RigMotion:
    """The same world motion through other joint frames: every joint's frame turned by a constant
    Q_j (G' = G Q_j), so offsets o'_c = Q_parent^T o_c and local rotations L' = Q_parent^T L Q_j.
    ``along_x``: Q_j puts the joint's first child's offset along its local +x (the orientation moves
    into the channels, as MotionBuilder exports), with a random roll; else Q_j is random."""
    sk = rig.skeleton
    rng = np.random.default_rng(seed)
    q = []
    for j in range(sk.num_joints):
        kids = sk.children(j)
        r = Rotation.random(random_state=rng).as_matrix()
        if along_x and kids and np.linalg.norm(sk.offsets_m[kids[0]]) > 1e-9:
            x = sk.offsets_m[kids[0]] / np.linalg.norm(sk.offsets_m[kids[0]])
            y = np.cross(x, r[:, 0])
            y /= np.linalg.norm(y)
            r = np.stack([x, y, np.cross(x, y)], axis=1)
        q.append(r)
    q = torch.as_tensor(np.stack(q))
    g, _ = rig.forward()
    g2 = g @ q
    offsets = sk.offsets_m.copy()
    for j, p in enumerate(sk.parents):
        if p >= 0:
            offsets[j] = q[p].numpy().T @ sk.offsets_m[j]
    local = globals_to_locals(g2, sk.parents)
    return RigMotion(
        Skeleton(sk.name, sk.joint_names, sk.parents, offsets),
        local,
        rig.root_position_m,
        rig.fps,
        rig.up_axis,
        rig.source,
        dict(rig.meta),
    )


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ra, rb = (rotvec_to_rotmat(torch.as_tensor(x, dtype=torch.float64)) for x in (a, b))
    cos = (((ra.transpose(-1, -2) @ rb).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return torch.arccos(cos).numpy()


@needs_shared
@pytest.mark.parametrize("along_x", [True, False])
def test_a_real_take_through_other_joint_frames_lands_on_the_same_smpl_pose(along_x):
    rig = read_rig(SHARED / "cmu-bvh/131_01.bvh").slice(0, 300)
    other = reframed(rig, 3, along_x)
    assert float((other.forward()[1] - rig.forward()[1]).abs().max()) < 1e-9  # one body, two rigs
    _, a = retarget(rig)
    _, b = retarget(other)
    assert a.retargeter.joint_map.name == b.retargeter.joint_map.name == "cmu_bvh30b"
    assert _angle(a.motion.poses, b.motion.poses).max() < 1e-6
    assert np.abs(a.motion.trans - b.motion.trans).max() < 1e-6
    assert list(a.reference.frames) == list(b.reference.frames)
    # The rest reference trusts the zero rotations: through the rewritten rig the body is broken.
    _, c = retarget(other, reference="rest")
    assert np.degrees(np.median(_angle(a.motion.poses, c.motion.poses)[:, 0])) > 30


def _smpl_motion(local: torch.Tensor) -> RigMotion:
    return RigMotion(smpl_skeleton(), local, torch.zeros(local.shape[0], 3, dtype=torch.float64), 30.0)


def _crouch_then_stand(frames_crouched: int, frames_standing: int) -> torch.Tensor:
    """SMPL local rotations: knees bent 60 degrees, hips 40, then standing straight."""
    t = frames_crouched + frames_standing
    poses = np.zeros((t, 24, 3))
    for side in ("left", "right"):
        poses[:frames_crouched, SMPL_JOINT_NAMES.index(f"{side}_hip"), 0] = -np.radians(40)
        poses[:frames_crouched, SMPL_JOINT_NAMES.index(f"{side}_knee"), 0] = np.radians(60)
    return rotvec_to_rotmat(torch.as_tensor(poses))


def test_the_reference_frames_are_the_standing_frames():
    rt = Retargeter(smpl_skeleton(), IDENTITY_MAP)
    ref = rt(_smpl_motion(_crouch_then_stand(30, 30)), fit_ground=False).reference
    assert ref.standing and len(ref.frames) >= 1 and set(ref.frames) <= set(range(30, 60))
    crouched = rt(_smpl_motion(_crouch_then_stand(30, 0)), fit_ground=False).reference
    assert not crouched.standing and "not all stand" in crouched.describe()


def test_standing_frames_stand_upright_facing_the_hips_and_shoulders():
    """Hand-computed: SMPL's own skeleton standing in its rest pose needs no turn (B = I: the same
    conversion as by the rest reference). Leaned forward as one piece by 12 degrees on every frame
    (pelvis turned, nothing else), its standing frames are taken to stand upright: B_pelvis =
    lean^T, and the converted pelvis stands upright, facing where the hips say. (The lean turns about
    the line through the hips, which it so leaves where it was: SMPL's rest hips are not quite level.)"""
    local = _crouch_then_stand(10, 30)
    rest = smpl_skeleton().rest_positions_m()
    hips = rest[SMPL_JOINT_NAMES.index("left_hip")] - rest[SMPL_JOINT_NAMES.index("right_hip")]
    lean = Rotation.from_rotvec(np.radians(12) * hips / np.linalg.norm(hips)).as_matrix()
    for turn in (np.eye(3), lean):
        lo = local.clone()
        lo[:, 0] = torch.as_tensor(turn)
        out = Retargeter(smpl_skeleton(), IDENTITY_MAP)(_smpl_motion(lo), fit_ground=False)
        np.testing.assert_allclose(out.reference.trunk_align[0], turn.T, atol=1e-9)
        # The chest faces where the shoulders do, whose rest line the lean turns by a hair.
        assert np.degrees(np.linalg.norm(Rotation.from_matrix(out.reference.trunk_align[1] @ turn).as_rotvec())) < 1.0
        assert np.abs(out.motion.poses[10:, 0]).max() < 1e-6  # the pelvis upright
        by_rest = Retargeter(smpl_skeleton(), IDENTITY_MAP, reference="rest")(_smpl_motion(lo), fit_ground=False).motion
        assert np.degrees(_angle(out.motion.poses, by_rest.poses)[10:, 0]).max() == pytest.approx(
            0 if turn is not lean else 12, abs=1e-4
        )


def test_a_clip_that_never_bends_a_knee_takes_its_hinge_from_the_reference_whatever_the_rig():
    """Standing still, only the arms swinging: too little knee bend to measure the hinge, so the
    fallback (SMPL's rest hinge carried onto the standing thigh) decides the thigh's twist, the
    same through any joint frames."""
    t = 40
    poses = np.zeros((t, 24, 3))
    poses[:, SMPL_JOINT_NAMES.index("left_shoulder"), 2] = np.linspace(-1.2, -0.2, t)
    poses[:, SMPL_JOINT_NAMES.index("right_elbow"), 1] = np.linspace(0.1, 1.5, t)
    rig = _smpl_motion(rotvec_to_rotmat(torch.as_tensor(poses)))
    other = reframed(rig, 11)
    a = Retargeter(rig.skeleton, IDENTITY_MAP)(rig, fit_ground=False)
    b = Retargeter(other.skeleton, IDENTITY_MAP)(other, fit_ground=False)
    assert _angle(a.motion.poses, b.motion.poses).max() < 1e-6
    legs = [SMPL_JOINT_NAMES.index(n) for n in ("left_hip", "right_hip", "left_knee", "right_knee")]
    assert np.abs(a.motion.poses[:, legs]).max() < 1e-6  # SMPL's own standing legs: no twist invented
    # Through the rewritten rig's rest, the thigh's roll would be read off its arbitrary frame.
    c = Retargeter(other.skeleton, IDENTITY_MAP, reference="rest")(other, fit_ground=False)
    assert np.abs(c.motion.poses[:, legs]).max() > 0.1


def test_globals_of_the_rewrite_differ_by_a_constant_turn():
    """The construction the tests above rely on: G' = G Q for each joint, every frame."""
    rig = _smpl_motion(_crouch_then_stand(5, 5))
    other = reframed(rig, 2)
    g, _ = rig.forward()
    g2, _ = other.forward()
    q = g.transpose(-1, -2) @ g2
    assert float((q - q[:1]).abs().max()) < 1e-9 and not torch.allclose(
        q[0], torch.eye(3, dtype=torch.float64).expand_as(q[0])
    )
    assert locals_to_globals(other.local_rotmats, SMPL_PARENTS).shape == g.shape
