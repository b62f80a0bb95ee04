"""Rotation conversions against scipy.spatial.transform, including the edge cases."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation, Slerp

from shapecast.geometry import rotations as rot


def _random_rotvecs(n=200, seed=0):
    r = Rotation.random(n, random_state=seed)
    edge = Rotation.from_rotvec(
        [
            [0, 0, 0],
            [1e-9, 0, 0],
            [math.pi, 0, 0],
            [0, math.pi, 0],
            [0, 0, -math.pi],
            [math.pi / math.sqrt(3)] * 3,
            [0, math.pi / 2, 0],  # gimbal lock of the protocol Euler angles
            [0, -math.pi / 2, 0],
        ]
    )
    return Rotation.concatenate([r, edge])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rotvec_rotmat_quat_match_scipy(dtype):
    r = _random_rotvecs()
    tol = 1e-5 if dtype == torch.float32 else 1e-10
    rv = torch.tensor(r.as_rotvec(), dtype=dtype)
    m = rot.rotvec_to_rotmat(rv)
    assert m.dtype == dtype
    np.testing.assert_allclose(m.numpy(), r.as_matrix(), atol=tol)
    # back to axis-angle: compare as rotations (at angle pi the sign of the axis is free)
    back = Rotation.from_rotvec(rot.rotmat_to_rotvec(m).double().numpy())
    assert np.all((back.inv() * r).magnitude() < 50 * tol)
    assert torch.all(rot.rotmat_to_rotvec(m).norm(dim=-1) <= math.pi + 1e-6)
    q = rot.rotvec_to_quat(rv).double().numpy()
    ref = r.as_quat()  # XYZW
    np.testing.assert_allclose(np.abs((q * ref).sum(-1)), 1.0, atol=tol)  # same up to sign
    np.testing.assert_allclose(rot.quat_to_rotmat(torch.tensor(ref, dtype=dtype)).numpy(), r.as_matrix(), atol=tol)
    np.testing.assert_allclose(np.abs((rot.rotmat_to_quat(m).double().numpy() * ref).sum(-1)), 1.0, atol=10 * tol)
    back_q = Rotation.from_rotvec(rot.quat_to_rotvec(torch.tensor(ref, dtype=dtype)).double().numpy())
    assert np.all((back_q.inv() * r).magnitude() < 50 * tol)


def test_quat_product_and_conjugate_match_scipy():
    p, q = _random_rotvecs(seed=1), _random_rotvecs(seed=2)
    qp, qq = torch.tensor(p.as_quat()), torch.tensor(q.as_quat())
    product = Rotation.from_quat(rot.quat_product(qp, qq).numpy())
    assert np.all((product.inv() * (p * q)).magnitude() < 1e-10)  # q first, then p
    inverse = Rotation.from_quat(rot.quat_conjugate(qp).numpy())
    assert np.all((inverse * p).magnitude() < 1e-10)
    # broadcast: one quaternion against a batch
    np.testing.assert_allclose(rot.quat_product(qp[:1], qq).numpy(), rot.quat_product(qp[:1].expand_as(qq), qq).numpy())


def test_batched_leading_dims_and_sixd_round_trip():
    rv = torch.tensor(_random_rotvecs(24).as_rotvec()).reshape(4, 8, 1, 3)
    m = rot.rotvec_to_rotmat(rv)
    assert m.shape == (4, 8, 1, 3, 3)
    six = rot.rotmat_to_sixd(m)
    assert six.shape == (4, 8, 1, 6)
    # 6D is the first two columns, column after column
    torch.testing.assert_close(six[..., :3], m[..., :, 0])
    torch.testing.assert_close(rot.sixd_to_rotmat(six), m)
    # a perturbed 6D vector still maps to a proper rotation
    noisy = rot.sixd_to_rotmat(six + 0.1 * torch.randn_like(six, dtype=six.dtype))
    eye = torch.eye(3, dtype=m.dtype).expand_as(noisy)
    torch.testing.assert_close(noisy @ noisy.transpose(-1, -2), eye)
    assert torch.allclose(torch.linalg.det(noisy), torch.ones(()).double())
    # compare as matrices: at angle pi, r and -r are the same rotation
    torch.testing.assert_close(rot.rotvec_to_rotmat(rot.sixd_to_rotvec(rot.rotvec_to_sixd(rv))), m, atol=1e-9, rtol=0)


def test_gradients_finite_at_zero_and_pi():
    rv = torch.tensor(
        [[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [math.pi - 1e-4, 0, 0]], dtype=torch.float64, requires_grad=True
    )
    rot.rotvec_to_rotmat(rv).sum().backward()
    assert torch.isfinite(rv.grad).all()
    # d R / d r at zero is the hat operator: R ~ I + [r]x
    eps = torch.tensor([1e-7, 0, 0], dtype=torch.float64)
    d = (rot.rotvec_to_rotmat(eps) - torch.eye(3, dtype=torch.float64)) / 1e-7
    torch.testing.assert_close(
        d, torch.tensor([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], dtype=torch.float64), atol=1e-6, rtol=0
    )


def _protocol_euler_reference(m: np.ndarray) -> np.ndarray:
    """Independent reference away from gimbal lock: the protocol's angles equal scipy's extrinsic
    'xyz' angles of the transposed matrix (derived by hand from E2 = -asin(R02) etc.)."""
    return Rotation.from_matrix(np.swapaxes(m, -1, -2)).as_euler("xyz")


def test_protocol_euler_matches_scipy_away_from_lock():
    r = Rotation.random(500, random_state=3)
    m = r.as_matrix()
    e = rot.rotmat_to_euler_protocol(torch.tensor(m)).numpy()
    np.testing.assert_allclose(e, _protocol_euler_reference(m), atol=1e-9)
    # and the exact formula of the Martinez et al. 2017 protocol
    e2 = -np.arcsin(m[:, 0, 2])
    e1 = np.arctan2(m[:, 1, 2] / np.cos(e2), m[:, 2, 2] / np.cos(e2))
    e3 = np.arctan2(m[:, 0, 1] / np.cos(e2), m[:, 0, 0] / np.cos(e2))
    np.testing.assert_allclose(e, np.stack([e1, e2, e3], -1), atol=1e-12)


def test_protocol_euler_gimbal_lock_special_case():
    # Hand-built matrices with R[0,2] exactly +1 and -1 (rows/columns of a proper rotation).
    s, c = math.sin(0.7), math.cos(0.7)
    plus = torch.tensor([[0.0, 0, 1], [s, c, 0], [-c, s, 0]], dtype=torch.float64)
    minus = torch.tensor([[0.0, 0, -1], [s, c, 0], [c, -s, 0]], dtype=torch.float64)
    for m in (plus, minus):
        assert torch.allclose(m @ m.T, torch.eye(3, dtype=torch.float64)) and torch.isclose(
            torch.linalg.det(m), torch.tensor(1.0, dtype=torch.float64)
        )
    # special case: E3 = 0, E2 = -pi/2 and E1 = atan2(R01, R02) for +1; E2 = +pi/2 for -1
    torch.testing.assert_close(
        rot.rotmat_to_euler_protocol(plus), torch.tensor([0.0, -math.pi / 2, 0.0], dtype=torch.float64)
    )
    torch.testing.assert_close(
        rot.rotmat_to_euler_protocol(minus), torch.tensor([math.pi, math.pi / 2, 0.0], dtype=torch.float64)
    )
    # batched with ordinary matrices, no NaN anywhere, gradient finite
    batch = torch.stack(
        [plus, minus, rot.rotvec_to_rotmat(torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64))]
    ).requires_grad_(True)
    e = rot.rotmat_to_euler_protocol(batch)
    assert torch.isfinite(e).all()
    e.sum().backward()
    assert torch.isfinite(batch.grad).all()


def test_protocol_euler_of_rotvec_and_identity():
    assert torch.equal(rot.rotvec_to_euler_protocol(torch.zeros(2, 3)), torch.zeros(2, 3))
    rv = torch.tensor([[0.0, 0.0, 0.4]], dtype=torch.float64)  # pure z rotation by 0.4
    e = rot.rotvec_to_euler_protocol(rv)
    # R01 = -sin(0.4), R00 = cos(0.4): E3 = -0.4 by the protocol formula
    torch.testing.assert_close(e, torch.tensor([[0.0, 0.0, -0.4]], dtype=torch.float64))


def test_slerp_matches_scipy():
    a, b = Rotation.random(2, random_state=5)
    t = np.linspace(0, 1, 7)
    ref = Slerp([0, 1], Rotation.concatenate([a, b]))(t)
    r0 = torch.tensor(a.as_rotvec()).expand(7, 3)
    r1 = torch.tensor(b.as_rotvec()).expand(7, 3)
    out = Rotation.from_rotvec(rot.rotvec_slerp(r0, r1, torch.tensor(t)).numpy())
    assert np.all((out.inv() * ref).magnitude() < 1e-9)
    # identical endpoints: no NaN, stays put
    same = rot.rotvec_slerp(r0, r0, torch.tensor(t))
    torch.testing.assert_close(same, r0)


def _per_rotation(kernel, shape, *inputs):
    """A one-rotation kernel of geometry.rotations_numba applied to each row of the inputs (N, ...)."""
    out = np.empty((len(inputs[0]), *shape))
    for i in range(len(out)):
        kernel(*(x[i] for x in inputs), out[i])
    return out


def test_numba_kernels_equal_scipy_including_near_zero_and_near_pi():
    from shapecast.geometry import rotations_numba as rn

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 300), [0.0, 1e-9, 1e-7, 1e-5], np.pi - np.logspace(-9, -1, 96)])
    rv = axes * angles[:, None]
    m = _per_rotation(rn.rotvec_to_rotmat, (3, 3), rv)
    np.testing.assert_allclose(m, Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)
    back = _per_rotation(rn.rotmat_to_rotvec, (3,), m)
    # Near pi the sign of the axis is a free choice: compare as rotations; elsewhere as vectors.
    np.testing.assert_allclose(_per_rotation(rn.rotvec_to_rotmat, (3, 3), back), m, atol=1e-9)
    np.testing.assert_allclose(back[:304], rv[:304], atol=1e-9)
    assert np.all(np.linalg.norm(back, axis=-1) <= np.pi + 1e-12)
    # The quaternion branch (angles over ~150 deg), its largest component x, y and z in turn.
    far = Rotation.from_rotvec(np.array([[2.9, 0, 0], [0, -3.0, 0.1], [0.2, 0, 3.1], [1.7, 1.7, 1.7]]))
    np.testing.assert_allclose(_per_rotation(rn.rotmat_to_rotvec, (3,), far.as_matrix()), far.as_rotvec(), atol=1e-12)
    a, b = rng.normal(size=(2, 50, 3))
    r = _per_rotation(rn.shortest_arc, (3, 3), a, b)
    ua, ub = _per_rotation(rn.unit, (3,), a), _per_rotation(rn.unit, (3,), b)
    np.testing.assert_allclose(ua, a / np.linalg.norm(a, axis=-1, keepdims=True), atol=1e-15)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", r, ua), ub, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", r, r), np.broadcast_to(np.eye(3), (50, 3, 3)), atol=1e-12)
    # The smallest such rotation: about a x b, by the angle between them.
    axis = np.cross(ua, ub)
    angle = np.arctan2(np.linalg.norm(axis, axis=-1), (ua * ub).sum(-1))
    np.testing.assert_allclose(
        r,
        Rotation.from_rotvec(axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle[:, None]).as_matrix(),
        atol=1e-12,
    )


def test_numba_products_equal_numpys():
    from shapecast.geometry import rotations_numba as rn

    a, b = np.random.default_rng(4).normal(size=(2, 20, 3, 3))
    v = a[:, 0]
    np.testing.assert_allclose(_per_rotation(rn.matmul, (3, 3), a, b), a @ b, atol=1e-14)
    np.testing.assert_allclose(_per_rotation(rn.matmul_tn, (3, 3), a, b), np.swapaxes(a, -1, -2) @ b, atol=1e-14)
    np.testing.assert_allclose(_per_rotation(rn.matvec, (3,), a, v), np.einsum("nij,nj->ni", a, v), atol=1e-14)
    np.testing.assert_allclose(_per_rotation(rn.matvec_tn, (3,), a, v), np.einsum("nji,nj->ni", a, v), atol=1e-14)
    np.testing.assert_allclose(_per_rotation(rn.cross, (3,), v, b[:, 1]), np.cross(v, b[:, 1]), atol=1e-14)


def test_numba_slerp_equals_geometrys_and_scipys():
    from shapecast.geometry import rotations_numba as rn

    r = Rotation.random(60, random_state=7).as_rotvec()
    r0, r1 = r[:30], r[30:]
    r1[:5] = r0[:5]  # identical endpoints: stays put
    r1[5:10] = r0[5:10] + 1e-9  # nearly identical: the linear branch
    r1[10:15] = (
        -r0[10:15]
        * (2 * np.pi - np.linalg.norm(r0[10:15], axis=-1, keepdims=True))
        / np.linalg.norm(r0[10:15], axis=-1, keepdims=True)
    )  # same rotations the long way round
    t = np.random.default_rng(8).uniform(0, 1, 30)
    t[:3] = [0.0, 1.0, 0.5]
    out = _per_rotation(rn.rotvec_slerp, (3,), r0, r1, t)
    ref = rot.rotvec_slerp(torch.tensor(r0), torch.tensor(r1), torch.tensor(t)).numpy()
    np.testing.assert_allclose(out, ref, atol=1e-12)
    for i in range(15, 30):  # against scipy's Slerp too
        want = Slerp([0, 1], Rotation.from_rotvec([r0[i], r1[i]]))([t[i]])
        assert (Rotation.from_rotvec(out[i]).inv() * want).magnitude()[0] < 1e-9


def test_numba_rotmat_gradient_equals_torch_autograd_including_near_zero():
    from shapecast.geometry import rotations_numba as rn

    rng = np.random.default_rng(9)
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    # Both sides of the Taylor branches (1e-6 for R, 1e-2 for its derivative) and up to pi.
    angles = np.concatenate(
        [rng.uniform(0, np.pi, 40), [0.0, 1e-8, 9e-7, 1.1e-6, 1e-4, 9e-3, 1.1e-2, 0.1], np.pi - np.logspace(-6, -1, 12)]
    )
    rv = axes * angles[:, None]
    g = rng.normal(size=(60, 3, 3))
    got = _per_rotation(rn.rotvec_to_rotmat_vjp, (3,), rv, g)
    r = torch.tensor(rv, requires_grad=True)
    (want,) = torch.autograd.grad((rot.rotvec_to_rotmat(r) * torch.tensor(g)).sum(), r)
    tiny = (angles > 0) & (angles < 1e-6)  # roma's R there is I + K, first order: its gradient too
    np.testing.assert_allclose(got[~tiny], want.numpy()[~tiny], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got[tiny], want.numpy()[tiny], atol=1e-5)
    # and against central differences of the numba rotation itself
    eps = 1e-6
    fd = np.stack(
        [
            (
                (
                    _per_rotation(rn.rotvec_to_rotmat, (3, 3), rv + eps * e)
                    - _per_rotation(rn.rotvec_to_rotmat, (3, 3), rv - eps * e)
                )
                * g
            ).sum((1, 2))
            / (2 * eps)
            for e in np.eye(3)
        ],
        -1,
    )
    np.testing.assert_allclose(got, fd, atol=1e-7)


def test_numba_forward_kinematics_equals_geometrys():
    from shapecast.body.smpl import SMPL_PARENTS, smpl_rest_joints_m
    from shapecast.geometry import rotations_numba as rn
    from shapecast.geometry.skeleton import forward_kinematics

    rest = smpl_rest_joints_m(torch.zeros(10)).double()
    offsets = torch.cat([rest[:1], rest[1:] - rest[list(SMPL_PARENTS[1:])]])
    rv = np.random.default_rng(4).normal(0, 1.0, (24, 3))
    rv[5] *= 3.1 / np.linalg.norm(rv[5])  # one near pi
    local, glob, pos = np.empty((24, 3, 3)), np.empty((24, 3, 3)), np.empty((24, 3))
    rn.forward_kinematics(rv, offsets.numpy(), np.array([max(p, 0) for p in SMPL_PARENTS]), local, glob, pos)
    want_glob, want_pos = forward_kinematics(rot.rotvec_to_rotmat(torch.tensor(rv))[None], offsets, SMPL_PARENTS)
    np.testing.assert_allclose(local, rot.rotvec_to_rotmat(torch.tensor(rv)).numpy(), atol=1e-12)
    np.testing.assert_allclose(glob, want_glob[0].numpy(), atol=1e-12)
    np.testing.assert_allclose(pos, want_pos[0].numpy(), atol=1e-12)


def test_plain_torch_quaternions_equal_romas_across_the_series_switch():
    """rotvec_to_quat, quat_to_rotvec and quat_product are written here (roma's import is too slow for
    the live start): equal to roma's on random rotations, on both sides of the small-angle series
    (switch at 1e-3), at 0, at pi, for q and -q; their gradient at the identity is finite and exact."""
    import roma

    near = [0.0, 1e-9, 0.999e-3, 1e-3, 1.001e-3, 2e-3, 2.001e-3, math.pi, math.pi - 1e-7]
    rv = torch.cat([torch.tensor([[a, 0.0, 0.0] for a in near], dtype=torch.float64), torch.randn(500, 3).double() * 2])
    torch.testing.assert_close(rot.rotvec_to_quat(rv), roma.rotvec_to_unitquat(rv), atol=1e-15, rtol=0)
    q = roma.rotvec_to_unitquat(rv)
    for quat in (q, -q):
        torch.testing.assert_close(rot.quat_to_rotvec(quat), roma.unitquat_to_rotvec(quat), atol=1e-14, rtol=0)
    p = roma.random_unitquat(len(q), dtype=torch.float64)
    torch.testing.assert_close(rot.quat_product(p, q), roma.quat_product(p, q), atol=1e-15, rtol=0)
    x = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    rot.quat_to_rotvec(rot.rotvec_to_quat(x)).sum().backward()
    torch.testing.assert_close(x.grad, torch.ones_like(x))  # the round trip is the identity map
