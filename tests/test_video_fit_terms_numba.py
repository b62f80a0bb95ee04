"""The twin pair ``video.fit_terms`` (torch, the reference) and ``video.fit_terms_numba`` (the causal
fit's compiled objective): each compiled term's value and the objective's gradient against torch
autograd of the reference terms, built as the causal fit poses them (float64), on random poses
around the landmarks of a known body; and its Adam against torch.optim.Adam."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from fixtures_video import synthetic_landmarks, walking_poses

from shapecast.body.smpl import smpl_rest_joints_m
from shapecast.data.store import Store
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.sample_data import VIDEO_SMPL
from shapecast.video import fit_terms_numba as K
from shapecast.video.fit import centred_px, focal_px
from shapecast.video.fit_terms import (
    FitConfig,
    FitTargets,
    FitTerms,
    causal_temporal_terms,
    data_terms,
    pose_terms,
    smpl_offsets,
    smpl_positions,
    widened_hips,
)

F64 = torch.float64
FRAME = 20


@pytest.fixture(scope="module", params=["synthetic walk", "real video fit"])
def frame(request):
    """One frame's landmarks of a known body, its visibility varied, and the shape's terms: a
    synthetic walk, or a body the video pipeline fitted to a real video (the bundled VIDEO_SMPL)."""
    if request.param == "synthetic walk":
        poses = walking_poses(30)
        betas = np.zeros(10)
        betas[:2] = 0.8, -0.5
    else:
        with Store(VIDEO_SMPL) as store:
            motion = store.motion("test.pose_1").slice(40, 70)
        poses, betas = motion.poses.astype(np.float64), motion.betas.astype(np.float64)
    lm, _ = synthetic_landmarks(poses, betas, noise_m=0.01)
    vis = np.random.default_rng(0).uniform(0.2, 1.0, (1, 33))
    world = torch.as_tensor(lm.world_m[FRAME : FRAME + 1])
    rest = smpl_rest_joints_m(torch.as_tensor(betas)).double()
    return poses[FRAME], lm, world, torch.as_tensor(vis), rest, request.param


def _reference(c, pos_s, offsets, tg, rotvec, hip_cam, f_px, fps, cfg, past, frame_index):
    """CausalFit's objective as it was built with torch (autograd): the reference terms."""
    rotmats = rotvec_to_rotmat(rotvec)
    glob, joints = smpl_positions(rotmats, None, offsets)
    terms = data_terms(c, pos_s, tg, joints, glob, hip_cam, f_px, 1.0, cfg)
    terms.update(causal_temporal_terms(c, rotvec, rotmats, joints, hip_cam, past, frame_index, fps, cfg))
    terms.update(pose_terms(c, rotvec, 1, cfg))
    return terms, joints.detach(), hip_cam.detach()


def _setup(frame, cfg, has_cam=1.0):
    _, lm, world, vis, rest, _ = frame
    c = FitTerms.build(cfg, torch.device("cpu"), F64)
    pos_s = widened_hips(c.pos_s, world, rest)
    offsets = smpl_offsets(rest)
    px = torch.as_tensor(centred_px(lm, slice(FRAME, FRAME + 1)))
    tg = FitTargets.build(c, world, vis, px, torch.tensor([has_cam], dtype=F64), cfg)
    return c, pos_s, offsets, tg, focal_px(lm.width, lm.height, cfg.field_of_view_deg), lm.fps


# (pose noise rad around the true pose, camera (x, y, z) m, history: frames fitted before (FRAME - k), has_cam)
CASES = [
    (0.05, (0.02, -0.01, 3.0), (), 1.0),  # near the landmarks: Huber's inner side mostly
    (0.6, (0.3, 0.2, 2.5), (FRAME - 1,), 1.0),  # far: the outer side, limits and depth order active
    (0.3, (0.0, 0.0, 0.45), (FRAME - 2, FRAME - 1), 1.0),  # the camera inside the body: depth clamp
    (0.4, (-0.2, 0.1, 3.5), (FRAME - 7, FRAME - 3), 1.0),  # frames skipped: k1 = 3, k0 = 4
    (1.2, (0.1, 0.0, 2.0), (FRAME - 2, FRAME - 1), 0.0),  # no camera estimate: no reprojection
]


@pytest.mark.parametrize("prior_weight", [2e-3, 0.0])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_objective_and_gradient_equal_torch_autograd_of_video_fits_terms(frame, case, prior_weight):
    noise, cam, before, has_cam = CASES[case]
    cfg = FitConfig(w_pose_prior=prior_weight)
    c, pos_s, offsets, tg, f_px, fps = _setup(frame, cfg, has_cam)
    rng = np.random.default_rng(case)
    true_pose = frame[0]

    # The frames before: nearby poses with their absolute joints (as CausalFit keeps them).
    past = []
    for i, f in enumerate(before):
        rv = torch.as_tensor(true_pose + rng.normal(0, 0.1, (24, 3)))
        _, joints = smpl_positions(rotvec_to_rotmat(rv[None]), None, offsets)
        past.append((f, rv, joints[0] + torch.tensor(cam, dtype=F64) * c.flip + 0.02 * i))
    rotvec = torch.as_tensor(true_pose + rng.normal(0, noise, (24, 3)))[None].requires_grad_(True)
    hip_cam = torch.tensor([cam], dtype=F64, requires_grad=True)
    terms, joints, _ = _reference(c, pos_s, offsets, tg, rotvec, hip_cam, f_px, fps, cfg, past, FRAME)
    loss = sum(terms.values())
    want_rv, want_cam = torch.autograd.grad(loss, (rotvec, hip_cam))

    kterms = K.terms_of(c, pos_s, offsets, cfg)
    hist = K.history_of([(f, rv.numpy(), a.numpy()) for f, rv, a in past], FRAME)
    g_rv, g_cam = np.empty((24, 3)), np.empty(3)
    got = K.objective(
        rotvec.detach()[0].numpy().copy(),
        hip_cam.detach()[0].numpy().copy(),
        kterms,
        K.weights_of(cfg, f_px, fps),
        K.targets_of(tg),
        hist,
        g_rv,
        g_cam,
    )
    np.testing.assert_allclose(got, float(loss.detach()), rtol=1e-9)
    scale = float(want_rv.abs().max())
    np.testing.assert_allclose(g_rv, want_rv[0].numpy(), rtol=1e-7, atol=1e-9 * scale)
    np.testing.assert_allclose(
        g_cam, want_cam[0].numpy(), rtol=1e-7, atol=1e-9 * max(float(want_cam.abs().max()), 1e-6)
    )

    # The case covers what it says (on the synthetic walk, which the cases were chosen on).
    if frame[-1] != "synthetic walk":
        return
    assert ("accel" in terms) == (len(before) == 2) and ("rot_velocity" in terms) == (len(before) >= 1)
    assert ("pose_prior" in terms) == (prior_weight > 0)
    matched = pos_s @ joints
    err = (matched - tg.pos).norm(dim=-1)[0]
    depth = (matched * c.flip + hip_cam.detach()[:, None])[0, :, 2]
    if case == 0:
        assert (err < cfg.huber_m).sum() >= 6
    if case == 1:
        assert (err > cfg.huber_m).sum() >= 6 and (err < cfg.huber_m).any()
        assert terms["limits"] > 0 and terms["depth_order"] > 0
        assert (tg.w_dz > 0).sum() > int(terms["depth_order"] > 0)  # some bones in order: relu inactive
    if case == 2:
        assert (depth < 0.1).any() and (depth > 0.1).any()
    if case == 4:
        assert float(terms["reprojection"].detach()) == 0.0


def test_adam_step_equals_torch_adam_with_two_parameter_groups():
    rng = np.random.default_rng(5)
    x0 = rng.normal(size=75)
    rotvec = torch.tensor(x0[:72].reshape(24, 3), requires_grad=True)
    hip = torch.tensor(x0[72:], requires_grad=True)
    lr = 0.04
    opt = torch.optim.Adam([{"params": [rotvec]}, {"params": [hip], "lr": lr * 0.2}], lr=lr)
    x, m, v = x0.copy(), np.zeros(75), np.zeros(75)
    rates = np.full(75, lr)
    rates[72:] *= 0.2
    for step in range(1, 4):  # the bias correction changes from step to step
        grad = rng.normal(size=75) * [1e-3, 1.0, 30.0][step - 1]
        rotvec.grad, hip.grad = torch.tensor(grad[:72].reshape(24, 3)), torch.tensor(grad[72:])
        opt.step()
        K.adam_step(x, grad, m, v, step, rates)
        np.testing.assert_allclose(x[:72], rotvec.detach().numpy().ravel(), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(x[72:], hip.detach().numpy(), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(m[:72], opt.state[rotvec]["exp_avg"].numpy().ravel(), rtol=1e-12)
        np.testing.assert_allclose(v[72:], opt.state[hip]["exp_avg_sq"].numpy(), rtol=1e-12)


def test_fit_steps_equal_torch_adam_on_the_reference_objective(frame):
    """The whole inner loop: six steps of the kernels against six of torch.optim.Adam on the torch
    objective, from moments carried over from three steps before (as over a segment's frames)."""
    cfg = FitConfig()
    c, pos_s, offsets, tg, f_px, fps = _setup(frame, cfg)
    rng = np.random.default_rng(11)
    x0 = np.concatenate([(frame[0] + rng.normal(0, 0.2, (24, 3))).ravel(), [0.05, 0.0, 3.0]])
    rotvec = torch.tensor(x0[None, :72].reshape(1, 24, 3), requires_grad=True)
    hip = torch.tensor(x0[None, 72:], requires_grad=True)
    opt = torch.optim.Adam([{"params": [rotvec]}, {"params": [hip], "lr": 0.04 * 0.2}], lr=0.04)
    for _ in range(9):
        opt.zero_grad()
        sum(_reference(c, pos_s, offsets, tg, rotvec, hip, f_px, fps, cfg, [], FRAME)[0].values()).backward()
        opt.step()
    x, m, v = x0.copy(), np.zeros(75), np.zeros(75)
    rates = np.full(75, 0.04)
    rates[72:] *= 0.2
    args = (
        rates,
        K.terms_of(c, pos_s, offsets, cfg),
        K.weights_of(cfg, f_px, fps),
        K.targets_of(tg),
        K.history_of([], FRAME),
    )
    assert K.fit_steps(x, m, v, K.fit_steps(x, m, v, 0, 3, *args), 6, *args) == 9
    np.testing.assert_allclose(x[:72], rotvec.detach().numpy().ravel(), atol=1e-9)
    np.testing.assert_allclose(x[72:], hip.detach().numpy().ravel(), atol=1e-9)


def test_body_and_wrapped_angles_equal_geometrys(frame):
    _, _, _, _, rest, _ = frame
    offsets = smpl_offsets(rest)
    rv = np.random.default_rng(2).normal(0, 1.5, (24, 3))
    rv[3] *= 4.0 / np.linalg.norm(rv[3])  # past pi
    local, glob, joints = np.empty((24, 3, 3)), np.empty((24, 3, 3)), np.empty((24, 3))
    kterms = K.terms_of(
        FitTerms.build(FitConfig(w_pose_prior=0.0), torch.device("cpu"), F64),
        torch.zeros(13, 24),
        offsets,
        FitConfig(w_pose_prior=0.0),
    )
    K.body(rv, kterms.offsets, kterms.parents, local, glob, joints)
    want_glob, want_joints = smpl_positions(rotvec_to_rotmat(torch.as_tensor(rv)[None]), None, offsets)
    np.testing.assert_allclose(glob, want_glob[0].numpy(), atol=1e-12)
    np.testing.assert_allclose(joints, want_joints[0].numpy(), atol=1e-12)
    wrapped = rv.copy()
    K.wrap_angles(wrapped)
    assert np.linalg.norm(wrapped, axis=-1).max() <= np.pi
    inside = np.linalg.norm(rv, axis=-1) <= np.pi
    assert 3 < inside.sum() < 23
    np.testing.assert_array_equal(wrapped[inside], rv[inside])  # within [0, pi]: untouched
    np.testing.assert_allclose(
        rotvec_to_rotmat(torch.as_tensor(wrapped)).numpy(), local, atol=1e-12
    )  # the same rotations
