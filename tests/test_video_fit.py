"""The SMPL fit on synthetic landmarks made from known SMPL motion, and its helpers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from fixtures_video import FPS, hip_centred, synthetic_clip

from shapecast.body.smpl import smpl_joints_m, smpl_rest_joints_m
from shapecast.errors import InputError
from shapecast.video import landmarks as L
from shapecast.video.fit import FitConfig, find_segments, fit_landmarks, hip_centre_in_camera, smooth_along_time
from shapecast.video.landmarks import MEDIAPIPE_TO_WORLD, Landmarks
from shapecast.video.tracking import select_track


def test_find_segments_joins_short_gaps_only():
    det = np.array([0, 1, 1, 0, 0, 1, 0, 0, 0, 0, 1, 1, 0], bool)
    np.testing.assert_array_equal(find_segments(det, 2), [-1, 0, 0, 0, 0, 0, -1, -1, -1, -1, 1, 1, -1])
    np.testing.assert_array_equal(find_segments(det, 4), [-1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1])
    assert (find_segments(np.zeros(4, bool), 3) == -1).all()


def test_smoothing_interpolates_unobserved_frames_linearly():
    y = np.stack([np.arange(10.0), -2 * np.arange(10.0)], 1)
    w = np.ones(10)
    w[3:7] = 0
    y_obs = y.copy()
    y_obs[3:7] = 99.0  # must be ignored
    out = smooth_along_time(y_obs, w, np.zeros(10, int), strength=5.0)
    np.testing.assert_allclose(out, y, atol=1e-6)  # a line has zero second difference


def test_hip_centre_from_projection_recovers_the_translation():
    rng = np.random.default_rng(1)
    cam_pts = rng.normal(scale=0.4, size=(1, 33, 3))  # hip-centred, camera axes (y down)
    t_true = np.array([0.3, -0.2, 4.0])
    f = 0.5 * 640 / np.tan(np.radians(60) / 2)
    p = cam_pts[0] + t_true
    image = np.stack([(f * p[:, 0] / p[:, 2] + 320) / 640, (f * p[:, 1] / p[:, 2] + 240) / 480], -1)[None]
    lm = Landmarks(cam_pts * MEDIAPIPE_TO_WORLD, image, np.ones((1, 33)), np.ones(1, bool), np.ones(1), 640, 480, FPS)
    est, w = hip_centre_in_camera(lm, 60.0)
    np.testing.assert_allclose(est[0], t_true, atol=1e-6)
    assert w[0] > 0


@pytest.fixture(scope="module")
def clip():
    return synthetic_clip(45)


def test_fit_recovers_pose_and_height(clip):
    poses, betas, lm, joints = clip
    res = fit_landmarks(lm, FitConfig(iterations=200))
    fitted = hip_centred(res.poses, res.betas)
    err_mm = 1000 * np.linalg.norm(fitted[:, :22] - joints[:, :22], axis=-1)
    assert err_mm.mean() < 30, err_mm.mean()
    assert abs(res.betas[0] - betas[0]) < 0.35  # height from bone lengths
    # Hinge joints stay on the anatomical side (knees flex about +x only).
    assert (res.poses[:, [4, 5], 0] > -0.15).all()
    assert res.fitted.all() and (res.segment == 0).all()
    # Translation: the camera saw the hips 3 m ahead; the world is the camera's, Y up, +Z towards it.
    hips = (res.joints_m[:, 1] + res.joints_m[:, 2]) / 2
    np.testing.assert_allclose(hips[:, :2], 0.0, atol=0.02)
    np.testing.assert_allclose(hips[:, 2], -3.0, atol=0.1)  # depth trades off against body size
    world = smpl_joints_m(torch.as_tensor(res.poses), torch.as_tensor(res.betas), torch.as_tensor(res.trans_m)).numpy()
    np.testing.assert_allclose(world, res.joints_m, atol=1e-4)  # trans follows SMPL's convention


def test_short_gap_is_interpolated_long_gap_splits(clip):
    poses, betas, lm, joints = clip
    short = lm.without(np.isin(np.arange(45), np.arange(20, 28)))  # 8 frames < 0.5 s
    res = fit_landmarks(short, FitConfig(iterations=150), betas=betas)
    assert res.fitted.all() and (res.segment == 0).all()
    fitted = hip_centred(res.poses, res.betas)
    gap_mm = 1000 * np.linalg.norm(fitted[20:28, :22] - joints[20:28, :22], axis=-1).mean()
    assert gap_mm < 80, gap_mm
    long = lm.without(np.isin(np.arange(45), np.arange(10, 30)))  # 20 frames > 0.5 s
    res = fit_landmarks(long, FitConfig(iterations=50), betas=betas)
    assert set(res.segment[:10]) == {0} and set(res.segment[30:]) == {1} and (res.segment[10:30] == -1).all()
    assert not res.fitted[10:30].any()


def test_no_person_raises(clip):
    lm = clip[2]
    with pytest.raises(InputError, match="no person"):
        fit_landmarks(lm.without(np.ones(lm.num_frames, bool)))


def test_select_track_keeps_the_large_central_person(clip):
    lm = clip[2]
    image = lm.image_xy.copy()
    # Frames 30..44: MediaPipe "jumped" to a small person in a corner.
    image[30:] = 0.05 + 0.2 * (image[30:] - 0.5) + [0.8, 0.1]
    jumped = Landmarks(lm.world_m, image, lm.visibility, lm.detected, lm.confidence, lm.width, lm.height, lm.fps)
    kept, tracks, chosen = select_track(jumped)
    assert tracks == 2 and chosen == 0
    assert kept.detected[:30].all() and not kept.detected[30:].any()


def test_forecast_holds_axes_the_model_never_saw_move():
    from shapecast.data.motion import Motion
    from shapecast.forecast.predictor import Predictor
    from shapecast.tasks.video import forecast_latest
    from shapecast.video.fit import FitResult

    std = np.full(72, 0.5, np.float32)
    std[54] = 1e-3  # an axis the training data kept still (as the elbow twist of retargeted CMU)
    predictor = Predictor.from_model("zero_velocity", fps=25.0, past_frames=10, mean=np.zeros(72, np.float32), std=std)
    poses = np.zeros((30, 24, 3), np.float32)
    poses[:, 18, 0] = 0.3  # dim 54: 300 std away from the training mean
    poses[:, 4, 0] = np.linspace(0.0, 4.0, 30)  # ends beyond mean + 5 std = 2.5
    motion = Motion(poses=poses, fps=25.0)
    fit = FitResult(poses, np.zeros(10), np.zeros((30, 3)), np.ones(30, bool), np.zeros(30, int), None, {})
    out = forecast_latest(motion, fit, predictor, seconds=0.4)
    pred = out.poses[out.predicted_from :]
    assert pred.shape == (10, 24, 3)
    np.testing.assert_allclose(out.poses[: out.predicted_from], poses[-10:])  # observed part unchanged
    np.testing.assert_allclose(pred[:, 18, 0], 0.3)  # held at the fitted value, not the model's
    np.testing.assert_allclose(pred[:, 4, 0], 2.5, atol=1e-6)  # the model saw the clipped input


def test_mediapipe_left_right_swaps_are_undone(clip):
    from shapecast.video.label_repair import fix_front_back, fix_leg_swaps
    from shapecast.video.landmarks import LEGS, MIRROR

    lm = clip[2]
    assert fix_front_back(lm)[1] == 0 and fix_leg_swaps(lm)[1] == 0  # nothing to undo: untouched
    swapped = lm.world_m.copy(), lm.image_xy.copy(), lm.visibility.copy()
    for a in swapped:
        a[10:18] = a[10:18][:, MIRROR]  # MediaPipe read frames 10..17 as seen from the back
    legs = np.arange(33)
    legs[LEGS] = MIRROR[LEGS]
    for a in swapped:
        a[30:34] = a[30:34][:, legs]  # and mixed up the legs in 30..33
    bad = Landmarks(*swapped, lm.detected, lm.confidence, lm.width, lm.height, lm.fps)
    fixed, flipped = fix_front_back(bad)
    fixed, leg_frames = fix_leg_swaps(fixed)
    assert (flipped, leg_frames) == (8, 12)  # the legs of 10..17 are fix_leg_swaps' to put back
    np.testing.assert_array_equal(fixed.world_m, lm.world_m)
    np.testing.assert_array_equal(fixed.image_xy, lm.image_xy)


def test_front_back_reading_is_chosen_by_anatomy_not_majority(clip):
    from shapecast.video.label_repair import MIRROR_UPPER, fix_front_back, forwardness
    from shapecast.video.landmarks import MIRROR

    lm = clip[2]
    assert (forwardness(lm.world_m) > 0).mean() > 0.9  # knees and elbows bend forwards
    assert (forwardness(lm.world_m[:, MIRROR]) < 0).mean() > 0.9  # mirrored labels: backwards
    # MediaPipe read 30 of the 45 frames from the back (labels swapped, depth kept): the majority
    # reading is the wrong one, the anatomical one is right.
    swapped = lm.world_m.copy(), lm.image_xy.copy(), lm.visibility.copy()
    for a in swapped:
        a[8:38] = a[8:38][:, MIRROR_UPPER]
    bad = Landmarks(*swapped, lm.detected, lm.confidence, lm.width, lm.height, lm.fps)
    fixed, flipped = fix_front_back(bad)
    assert flipped == 30
    np.testing.assert_array_equal(fixed.world_m, lm.world_m)
    np.testing.assert_array_equal(fixed.image_xy, lm.image_xy)


def test_widened_hips_map_smpl_hips_onto_wider_landmarks():
    """SMPL's hip joints, widened by the clip's width ratio, land on landmarks 1.8x as wide about the
    same centre (and the other rows are untouched)."""
    from shapecast.video.fit_terms import POSITIONS, correspondence_matrix, widened_hips

    rest = smpl_rest_joints_m(torch.zeros(10, dtype=torch.float64))
    centre, half = (rest[1] + rest[2]) / 2, (rest[1] - rest[2]) / 2
    world = torch.zeros(3, 33, 3, dtype=torch.float64)
    world[:, L.L_HIP], world[:, L.R_HIP] = centre + 1.8 * half, centre - 1.8 * half
    pos_s = correspondence_matrix([p[0] for p in POSITIONS], 24, "cpu", torch.float64)
    out = widened_hips(pos_s, world, rest)
    torch.testing.assert_close(out[-2] @ rest, world[0, L.L_HIP])
    torch.testing.assert_close(out[-1] @ rest, world[0, L.R_HIP])
    torch.testing.assert_close(out[:-2], pos_s[:-2])


def test_unmirror_maps_a_mirror_image_reading_back():
    """Hand-derived: a person facing the camera has the left wrist on the image's right (x = 0.7)
    and on SMPL's +x (0.3 m). In the mirror image it shows at x = 0.3, on the person's right side,
    so MediaPipe reports it as the RIGHT wrist at world x = -0.3."""
    from shapecast.video.label_repair import unmirror

    world, image, vis = np.zeros((1, 33, 3)), np.zeros((1, 33, 2)), np.zeros((1, 33))
    world[0, L.R_WRIST] = (-0.3, 0.1, 0.2)
    image[0, L.R_WRIST] = (0.3, 0.4)
    vis[0, L.R_WRIST] = 0.9
    back = unmirror(Landmarks(world, image, vis, np.ones(1, bool), np.ones(1), 640, 480, FPS))
    np.testing.assert_allclose(back.world_m[0, L.L_WRIST], (0.3, 0.1, 0.2))
    np.testing.assert_allclose(back.image_xy[0, L.L_WRIST], (0.7, 0.4))
    assert back.visibility[0, L.L_WRIST] == 0.9 and back.visibility[0, L.R_WRIST] == 0.0


def _other_view(lm: Landmarks, seed: int) -> Landmarks:
    rng = np.random.default_rng(seed)
    return Landmarks(
        lm.world_m + rng.normal(0, 0.01, lm.world_m.shape),
        lm.image_xy + rng.normal(0, 0.002, lm.image_xy.shape),
        lm.visibility * 0.8,
        lm.detected.copy(),
        lm.confidence.copy(),
        lm.width,
        lm.height,
        lm.fps,
    )


def test_views_that_agree_are_averaged(clip):
    from shapecast.video.label_repair import combine_views

    lm = clip[2]
    other = _other_view(lm, 1)
    combined, disagreed = combine_views(lm, other)
    assert disagreed == 0
    np.testing.assert_allclose(combined.world_m, (lm.world_m + other.world_m) / 2)
    np.testing.assert_allclose(combined.image_xy, (lm.image_xy + other.image_xy) / 2)
    np.testing.assert_allclose(combined.visibility, 0.9 * lm.visibility)


def test_where_views_disagree_the_steadier_one_is_kept(clip):
    """The direct view reads the body from the back in two runs of frames (its torso's left and
    right jump 4 times), the mirror view never: there, only the mirror view counts; its leg labels
    also decide where the direct view swapped only the legs. A frame that one view missed keeps the
    other, and where the views found different people only the steadier one is kept."""
    from shapecast.video.label_repair import MIRROR_LEGS, MIRROR_UPPER, combine_views, label_flips

    good = clip[2]
    direct = _other_view(good, 2)
    mirrored = _other_view(good, 3)
    world, image, vis = direct.world_m.copy(), direct.image_xy.copy(), direct.visibility.copy()
    for a in (world, image, vis):
        a[5:12] = a[5:12][:, MIRROR_UPPER]
        a[20:26] = a[20:26][:, MIRROR_UPPER]
        a[30:34] = a[30:34][:, MIRROR_LEGS]
    detected = direct.detected.copy()
    detected[40] = False
    mirror_image = mirrored.image_xy.copy()
    mirror_image[36:38] += 0.4  # someone else
    direct = Landmarks(world, image, vis, detected, direct.confidence, good.width, good.height, good.fps)
    mirrored = Landmarks(
        mirrored.world_m,
        mirror_image,
        mirrored.visibility,
        mirrored.detected,
        mirrored.confidence,
        good.width,
        good.height,
        good.fps,
    )
    assert label_flips(direct) == 4 and label_flips(mirrored) == 0
    combined, disagreed = combine_views(direct, mirrored)
    assert disagreed == 13
    only_mirror = np.r_[5:12, 20:26, 36:38, 40]
    np.testing.assert_allclose(combined.world_m[only_mirror], mirrored.world_m[only_mirror])
    np.testing.assert_allclose(combined.image_xy[only_mirror], mirrored.image_xy[only_mirror])
    both = np.setdiff1d(np.arange(good.num_frames), only_mirror)
    unswapped = direct.world_m.copy()
    unswapped[30:34] = unswapped[30:34][:, MIRROR_LEGS]
    np.testing.assert_allclose(combined.world_m[both], (unswapped[both] + mirrored.world_m[both]) / 2)
    assert combined.detected.all()
    # The views swapped: the same result.
    again, _ = combine_views(mirrored, direct)
    np.testing.assert_allclose(again.world_m, combined.world_m)


def test_pose_prior_term_pulls_the_fit_towards_common_poses(clip):
    from shapecast.body.pose_prior import PosePrior

    lm = clip[2]
    nll = PosePrior.load().nll
    free, held = (fit_landmarks(lm, FitConfig(iterations=40, w_pose_prior=w)) for w in (0.0, 0.05))
    assert "pose_prior" in held.loss and "pose_prior" not in free.loss
    assert float(nll(torch.as_tensor(held.poses)).mean()) < float(nll(torch.as_tensor(free.poses)).mean()) - 5
