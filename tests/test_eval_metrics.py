"""Metric values on hand-derived cases and against scipy; Euler conversion edge cases."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from shapecast.data.representation import get_representation
from shapecast.evaluation.metrics import (
    euler_error,
    euler_features,
    expmap_error,
    kept_columns,
    mpjpe_mm,
    normalised_mse,
)
from shapecast.geometry.rotations import rotmat_to_euler_protocol


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return [[1, 0, 0], [0, c, -s], [0, s, c]]


def test_protocol_euler_equals_scipy_extrinsic_xyz_of_transpose():
    # Slabaugh's formulas on R are scipy's extrinsic "xyz" angles of R^T (independent reference).
    rotvecs = Rotation.random(64, random_state=1).as_rotvec()
    features = np.concatenate([np.full((64, 3), 7.0), rotvecs, 0.5 * rotvecs], axis=1)  # translation + 2 joints
    got = euler_features(torch.tensor(features), rotation_start=3).numpy()
    mats = Rotation.from_rotvec(np.concatenate([rotvecs, 0.5 * rotvecs])).as_matrix()
    ref = Rotation.from_matrix(np.transpose(mats, (0, 2, 1))).as_euler("xyz")
    np.testing.assert_allclose(got[:, :3], 7.0)
    np.testing.assert_allclose(got[:, 3:6], ref[:64], atol=1e-12)
    np.testing.assert_allclose(got[:, 6:9], ref[64:], atol=1e-12)


def test_protocol_euler_single_axis_hand_cases():
    # Rodrigues of (a, 0, 0) is Rx(a): E1 = atan2(R12, R22) = atan2(-sin a, cos a) = -a.
    e = euler_features(torch.tensor([[0.3, 0.0, 0.0], [0.0, 0.0, -0.2], [0.0, 0.0, 0.0]], dtype=torch.float64), 0)
    np.testing.assert_allclose(e.numpy(), [[-0.3, 0, 0], [0, 0, 0.2], [0, 0, 0]], atol=1e-15)


@pytest.mark.parametrize("a", [0.0, 0.4, -1.1])
def test_protocol_euler_gimbal_lock(a):
    c, s = math.cos(a), math.sin(a)
    # R^T = Ry(-pi/2) Rx(a): R[0,2] = +1 exactly -> E2 = -pi/2, E3 = 0, E1 = atan2(R01, R02) = 0.
    r_pos = torch.tensor([[0, 0, 1], [-s, c, 0], [-c, -s, 0]], dtype=torch.float64)
    # R^T = Ry(+pi/2) Rx(a): R[0,2] = -1 exactly -> E2 = +pi/2, E1 = atan2(+0, -1) = pi.
    r_neg = torch.tensor([[0, 0, -1], [s, c, 0], [c, -s, 0]], dtype=torch.float64)
    np.testing.assert_allclose(rotmat_to_euler_protocol(r_pos).numpy(), [0, -math.pi / 2, 0], atol=1e-15)
    np.testing.assert_allclose(rotmat_to_euler_protocol(r_neg).numpy(), [math.pi, math.pi / 2, 0], atol=1e-15)
    # Neither branch may produce NaN, and the batch form agrees with the single matrices.
    both = rotmat_to_euler_protocol(torch.stack([r_pos, r_neg, torch.tensor(_rx(a), dtype=torch.float64)]))
    assert torch.isfinite(both).all()
    np.testing.assert_allclose(both[2].numpy(), [-a, 0, 0], atol=1e-15)


def test_euler_error_root_columns_and_std_filter():
    t = 5
    gt = torch.zeros(1, t, 12, dtype=torch.float64)  # 4 triples, smpl-like: root 0:3
    a = torch.linspace(0.1, 0.5, t, dtype=torch.float64)
    gt[0, :, 3] = a  # joint 1 rotates about x: Euler -a
    gt[0, :, 8] = 0.3  # joint 2 constant about z: std 0 -> dropped
    gt[0, :, 9] = 0.9e-4 * torch.tensor([1, -1, 1, -1, 1.0], dtype=torch.float64)  # joint 3: small wiggle
    gt[0, :, 0] = a  # root moves: ignored
    pred = torch.zeros_like(gt)
    pred[0, :, 3] = 0.2
    pred[0, :, 8] = 0.5
    pred[0, :, 9] = 0.7
    pred[0, :, 0:3] = 1.0
    err = euler_error(pred, gt, rotation_start=0, ignored=slice(0, 3))
    # joint 3's column: std of 0.9e-4 * (1, -1, 1, -1, 1) is 0.88e-4 <= 1e-4, so only joint 1's
    # x angle counts: |a - 0.2|.
    np.testing.assert_allclose(err[0].numpy(), (a - 0.2).abs().numpy(), atol=1e-12)
    # Above the threshold the column counts.
    gt[0, :, 9] *= 2
    err2 = euler_error(pred, gt, rotation_start=0, ignored=slice(0, 3))
    assert (err2[0] > 0.6).all()


def test_std_filter_uses_population_std():
    # values [-d, +d]: population std d, sample std d * sqrt(2); d between 1e-4 / sqrt(2) and 1e-4.
    d = 0.8e-4
    gt = torch.tensor([[[-d], [d]]], dtype=torch.float64)
    assert not kept_columns(gt, ignored=[]).any()
    assert kept_columns(gt * 1.3, ignored=[]).all()


def test_euler_error_h36m_layout_matches_literal_recipe():
    # A literal numpy port of the published per-window computation as an independent reference.
    rng = np.random.default_rng(3)
    gt = rng.normal(0, 0.4, (3, 25, 99))
    gt[:, :, 30:36] = 0.0  # two joints never move
    pred = gt[:, :1].repeat(25, axis=1) + rng.normal(0, 0.01, (3, 25, 99))
    ref = np.zeros((3, 25))
    for i in range(3):
        g, p = gt[i].copy(), pred[i].copy()
        for x in (g, p):
            for j in range(25):
                for k in range(3, 97, 3):
                    m = Rotation.from_rotvec(x[j, k : k + 3]).as_matrix()
                    x[j, k : k + 3] = Rotation.from_matrix(m.T).as_euler("xyz")
        g[:, 0:6] = 0
        p[:, 0:6] = 0
        use = np.where(np.std(g, 0) > 1e-4)[0]
        ref[i] = np.sqrt(((g[:, use] - p[:, use]) ** 2).sum(1))
    got = euler_error(torch.tensor(pred), torch.tensor(gt), rotation_start=3, ignored=slice(0, 6))
    np.testing.assert_allclose(got.numpy(), ref, atol=1e-9)


def test_expmap_error_and_normalised_mse_hand_values():
    gt = torch.zeros(1, 2, 6)
    pred = torch.zeros(1, 2, 6)
    pred[0, 0, 3:6] = torch.tensor([3.0, 4.0, 0.0])
    pred[0, 1, 0:3] = 10.0  # root columns: ignored
    np.testing.assert_allclose(expmap_error(pred, gt, slice(0, 3))[0].numpy(), [5.0, 0.0])
    np.testing.assert_allclose(normalised_mse(pred, gt, slice(0, 3))[0].numpy(), [25.0 / 3, 0.0])


def test_mpjpe_of_known_offset():
    gt = torch.randn(2, 4, 17, 3)
    offset = torch.tensor([0.003, -0.004, 0.012])  # 13 mm
    np.testing.assert_allclose(mpjpe_mm(gt + offset, gt).numpy(), 13.0, rtol=1e-5)
    # only some joints displaced: the mean over the chosen joints
    pred = gt.clone()
    pred[..., 0, :] += torch.tensor([0.0, 0.02, 0.0])
    np.testing.assert_allclose(mpjpe_mm(pred, gt, joints=[0, 1]).numpy(), 10.0, rtol=1e-5)
    np.testing.assert_allclose(mpjpe_mm(pred, gt).numpy(), 20.0 / 17, rtol=1e-5)


def test_mpjpe_by_fk_of_h36m_features_hand_derived():
    # Bend one elbow (joint 18, LeftForeArm) by theta: its child chain (hand, thumb, wrist end...)
    # swings on a circle; with the rest bone lengths the displacement is 2 L sin(theta / 2).
    rep = get_representation("h36m99")
    skel = rep.skeleton()
    gt = torch.zeros(1, 1, 99, dtype=torch.float64)
    pred = gt.clone()
    theta = 0.7
    pred[0, 0, 3 + 3 * 18 + 0] = theta  # about x: bones along y move
    pos_gt = rep.joints_m(rep.zero_root(gt, translation=True))
    pos_pred = rep.joints_m(rep.zero_root(pred, translation=True))
    rest = torch.as_tensor(skel.rest_positions_m())
    elbow = rest[18]
    moved = [j for j in range(32) if (pos_pred[0, 0, j] - pos_gt[0, 0, j]).norm() > 1e-9]
    expected = sum(2 * (rest[j] - elbow).norm() * math.sin(theta / 2) for j in moved) / 32 * 1000
    assert set(moved) == {19, 20, 21, 22, 23}
    np.testing.assert_allclose(mpjpe_mm(pos_pred, pos_gt).item(), float(expected), rtol=1e-9)
