"""Robust inputs and augmentation: the std floor, mirroring, speed, root-yaw canonicalisation and
the Predictor's out-of-range check (docs/models.md, "Robust inputs and augmentation")."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from bundled_models import without_the_floor
from models_synthetic import write_synthetic_store
from scipy.spatial.transform import Rotation

from shapecast import Predictor
from shapecast.data.augment import (
    Augmentation,
    canonical_yaw,
    change_speed,
    heading,
    mirror_columns,
    mirror_features,
    rotate_yaw,
)
from shapecast.data.representation import get_representation
from shapecast.data.store import Store
from shapecast.data.windows import WindowBatchSampler, WindowDataset, floored_std, normalise
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.sample_data import CMU_SMPL
from shapecast.training.config import TrainConfig
from shapecast.training.trainer import train

SMPL = get_representation("smpl72")
M = np.diag([-1.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_synthetic_store(tmp_path_factory.mktemp("robust") / "s.h5")


def _train(store: Path, out: Path, steps: int, **data) -> Path:
    cfg = TrainConfig.from_dict(
        {
            "model": {"name": "dct_mlp", "num_blocks": 2, "output_frames": 5},
            "data": {"store": str(store), "past_frames": 10, "future_frames": 5, **data},
            "optim": {"iterations": steps, "batch_size": 32, "lr": 3e-3},
            "eval": {"every": steps, "windows": 8, "future_frames": 5},
            "run": {"out_dir": str(out), "progress": False, "num_threads": 1, "seed": 1},
        }
    )
    train(cfg)
    return out / "last.pt"


@pytest.fixture(scope="module")
def robust_checkpoint(store, tmp_path_factory):
    """Every option on; trained briefly (the yaw test needs a model, not a good one)."""
    return _train(
        store,
        tmp_path_factory.mktemp("robust_run"),
        30,
        std_floor=0.1,
        canonical_yaw=True,
        mirror=0.5,
        speed=[0.8, 1.25],
    )


def _random_rotvecs(n: int, seed: int, scale: float = 1.0) -> np.ndarray:
    return Rotation.random(n, random_state=seed).as_rotvec() * scale


# --- the std floor ------------------------------------------------------------------------------
def test_a_column_constant_in_training_gives_bounded_inputs(store, robust_checkpoint):
    floor = 0.1
    with Store(store) as s:
        raw_std, constant = torch.as_tensor(s.std), torch.as_tensor(s.constant_dims)
    assert constant[-3:].all()  # the synthetic store's last joint never moves
    scale = floored_std(raw_std, SMPL, floor, constant)
    assert (scale >= floor).all() and torch.equal(
        scale.reshape(24, 3)[:, 0:1].expand(24, 3), scale.reshape(24, 3)
    )  # one per joint
    # The trainer uses and stores exactly this normalisation; the Predictor takes it from there.
    p = Predictor.load(robust_checkpoint, range_check=False)
    torch.testing.assert_close(p.std, scale)
    x = torch.as_tensor(_random_rotvecs(200 * 24, 0)).reshape(200, 72).float()
    x[:, -3:] = torch.tensor([math.pi, -math.pi, math.pi]) / math.sqrt(3)  # a pi rotation in the constant joint
    x[:100, -3] = -math.pi  # and pi-sized single values
    bound = (math.pi + p.mean.abs()) / floor
    norm = normalise(x, p.mean, p.std)
    assert (norm.abs() <= bound).all()
    assert norm[:, -3:].abs().max() > 10  # the bound is what holds them, not a small input
    assert torch.equal(floored_std(raw_std, SMPL, 0.0), raw_std)  # no floor: the store's per-column std


def test_old_checkpoints_keep_their_statistics(tmp_path):
    """A checkpoint from before the options (no canonical_yaw in its config, no canonical_smpl key)
    is used as it was: its own statistics, inputs as they come, the raw model's forecast."""
    from shapecast.forecast.checkpoint import load_checkpoint, save_checkpoint
    from shapecast.forecast.predictor import bundled_checkpoint

    ckpt = load_checkpoint(bundled_checkpoint("dct_mlp"))
    ckpt.pop("canonical_smpl")
    ckpt["train_config"]["data"].pop("canonical_yaw")
    save_checkpoint(tmp_path / "old.pt", ckpt)
    p = Predictor.load(tmp_path / "old.pt", device="cpu", range_check=False)
    mean, std = torch.as_tensor(ckpt["stats"]["mean"]), torch.as_tensor(ckpt["stats"]["std"])
    assert torch.equal(p.std, std) and not p.canonical_yaw and not p.canonical_smpl
    past = _real_test_windows(p.past_frames)[:4]
    with torch.no_grad():
        before = p.model((past - mean) / std, 10) * std + mean
    before[..., p.hold_dims] = past[:, -1:, p.hold_dims]
    assert torch.equal(p.predict_features(past, 10), before)
    assert Predictor.load(device="cpu").canonical_smpl  # the bundled one is trained on canonical poses


@pytest.mark.parametrize(
    "data, problem", [({"mirror": 1.5}, "mirror"), ({"speed": [1.25, 0.8]}, "speed"), ({"speed": [1.0]}, "speed")]
)
def test_bad_settings_are_input_errors(store, tmp_path, data, problem):
    from shapecast.errors import InputError

    with pytest.raises(InputError, match=problem):
        _train(store, tmp_path, 1, **data)


def test_canonical_yaw_is_refused_where_it_is_not_implemented(tmp_path):
    from shapecast.data.store import StoreWriter
    from shapecast.errors import InputError

    path = tmp_path / "h.h5"
    with StoreWriter(path, kind="h36m", representation="h36m99", fps=25) as w:
        w.add("a", np.random.default_rng(0).normal(0, 0.3, (40, 99)), split="train")
        w.finish()
    with pytest.raises(InputError, match="smpl72 only"):
        WindowDataset(path, past_frames=5, future_frames=5, canonical_yaw=True)
    ds = WindowDataset(
        path, past_frames=5, future_frames=5, std_floor=0.1, augment=Augmentation(mirror=0.5)
    )  # these work for h36m99
    assert torch.all(ds.std[:3] == 100.0) and torch.all(ds.std[3:] >= 0.1)  # translation floor 0.1 m = 100 mm


# --- mirroring ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["smpl72", "h36m99", "cmu117"])
def test_mirror_is_an_involution_and_the_reflection_of_every_rotation(name):
    rep = get_representation(name)
    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.normal(0, 1, (6, rep.dim)))
    x[:, list(rep.rotation_dims)] = torch.as_tensor(_random_rotvecs(6 * rep.num_joints, 1, 0.999)).reshape(6, -1)
    mirrored = mirror_features(x, rep)
    assert torch.equal(mirror_features(mirrored, rep), x)
    source, _ = mirror_columns(name)
    twin = [(int(source[rep.rotation_start + 3 * j]) - rep.rotation_start) // 3 for j in range(rep.num_joints)]
    got = (
        Rotation.from_rotvec(rep.features_to_rotvecs(mirrored).reshape(-1, 3).numpy())
        .as_matrix()
        .reshape(6, rep.num_joints, 3, 3)
    )
    orig = (
        Rotation.from_rotvec(rep.features_to_rotvecs(x).reshape(-1, 3).numpy())
        .as_matrix()
        .reshape(6, rep.num_joints, 3, 3)
    )
    np.testing.assert_allclose(got, M @ orig[:, twin] @ M, atol=1e-12)  # M R M of the other side's joint
    if rep.translation_dims:
        t = list(rep.translation_dims)
        np.testing.assert_array_equal(mirrored[:, t].numpy(), x[:, t].numpy() * np.array([-1.0, 1.0, 1.0]))


def _twins(rep) -> list[int]:
    source, _ = mirror_columns(rep.name)
    return [(int(source[rep.rotation_start + 3 * j]) - rep.rotation_start) // 3 for j in range(rep.num_joints)]


@pytest.mark.parametrize("name", ["smpl72", "h36m99", "cmu117"])
def test_fk_of_a_mirrored_pose_is_the_mirrored_skeleton(name):
    from shapecast.geometry.skeleton import forward_kinematics

    rep = get_representation(name)
    twin = _twins(rep)
    x = torch.zeros(8, rep.dim, dtype=torch.float64)
    x[:, list(rep.rotation_dims)] = torch.as_tensor(_random_rotvecs(8 * rep.num_joints, 2, 0.6)).reshape(8, -1)
    if rep.translation_dims:
        x[:, list(rep.translation_dims)] = torch.as_tensor(np.random.default_rng(3).normal(0, 300, (8, 3)))
    mirrored = mirror_features(x, rep)
    sk = rep.skeleton()  # smpl72: the mannequin rest skeleton of zero betas

    def fk(features: torch.Tensor, offsets: np.ndarray) -> np.ndarray:
        rot = rep.features_to_local_rotmats(features)
        return forward_kinematics(rot, torch.as_tensor(offsets), sk.parents, rep.root_position_m(features))[1].numpy()

    # Exact on the skeleton made symmetric: the mirror image of each joint is its twin's reflection.
    sym = (sk.offsets_m + sk.offsets_m[twin] @ M) / 2
    np.testing.assert_allclose(fk(mirrored, sym), fk(x, sym)[:, twin] @ M, atol=1e-9)
    # On the real rest skeleton the error is bounded by the offsets' asymmetry |M o_twin(j) - o_j|
    # summed along the chain to the root (rotations keep lengths). Measured, largest per offset:
    # mannequin SMPL 5.0 cm (head; elbows 4.3, spine/neck 1.9-2.4, midline joints up to 1.1 cm off
    # x = 0), 15.4 cm summed at the hands; H3.6M 3.8 cm (its wrist ends: 100 vs 137.5 mm);
    # CMU 1.2 cm (humerus), 3.2 cm summed.
    steps = np.linalg.norm(sk.offsets_m[twin] @ M - sk.offsets_m, axis=-1)
    bound = np.zeros(sk.num_joints)
    for j, p in enumerate(sk.parents):
        bound[j] = steps[j] + (bound[p] if p >= 0 else 0.0)
    assert steps.max() < {"smpl72": 0.051, "h36m99": 0.038, "cmu117": 0.013}[name], steps.max()
    joints = rep.joints_m(x).numpy()
    err = np.linalg.norm(rep.joints_m(mirrored).numpy() - joints[:, twin] @ M, axis=-1).max(0)
    assert (err <= bound + 1e-9).all(), (err - bound).max()
    # A wrong mirror would be far off: the joints themselves spread over more than the bound.
    assert np.linalg.norm(joints[:, twin] @ M - joints, axis=-1).max() > 5 * bound.max()


def test_mirroring_commutes_with_a_model_trained_with_mirroring(store, tmp_path):
    """mirror(forecast(x)) vs forecast(mirror(x)) on the test windows, relative to how far the
    forecasts move from zero-velocity: mirror training makes the model nearly equivariant, and
    clearly more so than the same training without it. Measured (gap with / without mirroring):
    200 steps 0.34 / 1.17, 400 steps 0.25 / 1.12, 800 steps 0.18 / 1.07."""
    with_mirror = Predictor.load(_train(store, tmp_path / "m", 300, std_floor=0.1, mirror=0.5), range_check=False)
    without = Predictor.load(_train(store, tmp_path / "n", 300, std_floor=0.1), range_check=False)
    ds = WindowDataset(store, "test", 10, 5, random_crop=False, stride=3, normalise=False)
    past = torch.cat([ds.window(i)["past"] for i in range(len(ds))]).double()

    def gap(p: Predictor) -> float:
        forecast = p.predict_features(past, 5)
        of_mirror = p.predict_features(mirror_features(past, SMPL), 5)
        moved = (forecast - past[:, -1:]).abs().mean()
        return float((mirror_features(forecast, SMPL) - of_mirror).abs().mean() / moved)

    g_with, g_without = gap(with_mirror), gap(without)
    assert g_with < 0.4 and g_with < 0.5 * g_without, (g_with, g_without)


# --- speed --------------------------------------------------------------------------------------
def test_speed_factor_one_is_the_window_and_two_every_other_frame():
    x = torch.as_tensor(_random_rotvecs(2 * 40 * 24, 4)).reshape(2, 40, 72).float()
    assert torch.equal(change_speed(x, 1.0, 20, SMPL), x[:, :20])
    assert torch.equal(change_speed(x, torch.tensor([2.0, 2.0]), 20, SMPL), x[:, 0:39:2])
    half = change_speed(x, 0.5, 5, SMPL)[:, 1]  # halfway between frames 0 and 1: the geodesic midpoint
    a = Rotation.from_rotvec(x[:, 0].reshape(-1, 3).double().numpy())
    b = Rotation.from_rotvec(x[:, 1].reshape(-1, 3).double().numpy())
    mid = a * Rotation.from_rotvec((a.inv() * b).as_rotvec() / 2)
    assert ((Rotation.from_rotvec(half.reshape(-1, 3).double().numpy()).inv() * mid).magnitude() < 1e-5).all()
    with pytest.raises(ValueError, match="input frames"):
        change_speed(x, 3.0, 20, SMPL)


def test_speed_augmented_windows_in_the_dataset(store):
    plain = WindowDataset(store, "train", 10, 5, normalise=False, seed=2)
    same = WindowDataset(store, "train", 10, 5, normalise=False, seed=2, augment=Augmentation(speed=(1.0, 1.0)))
    a, b = WindowBatchSampler(plain, 64).batch(5), WindowBatchSampler(same, 64).batch(5)
    assert torch.equal(a["past"], b["past"]) and torch.equal(a["future"], b["future"])
    fast = WindowDataset(store, "train", 10, 5, normalise=False, seed=2, augment=Augmentation(speed=(2.0, 2.0)))
    batch = WindowBatchSampler(fast, 64).batch(5)
    with Store(store) as s:
        for i in range(64):
            seq = s.features(fast.all_names[int(batch["sequence"][i])])
            start = int(batch["start"][i])
            window = torch.cat([batch["past"][i], batch["future"][i]])
            assert torch.equal(window, torch.as_tensor(seq[start : start + 29 : 2]))


# --- canonical yaw ------------------------------------------------------------------------------
def test_canonical_yaw_zeroes_the_last_heading_and_is_undone():
    x = torch.as_tensor(_random_rotvecs(3 * 12 * 24, 5, 0.9)).reshape(3, 12, 72)
    canon, yaw = canonical_yaw(x, SMPL)
    assert heading(canon[:, -1], SMPL).abs().max() < 1e-9
    torch.testing.assert_close(canon[..., 3:], x[..., 3:], rtol=0, atol=0)  # only the root turns
    back = rotate_yaw(canon, yaw, SMPL)
    torch.testing.assert_close(rotvec_to_rotmat(back[..., :3]), rotvec_to_rotmat(x[..., :3]), rtol=0, atol=1e-9)
    # A turn about +Y keeps the y row of the root's matrix: its tilt is unchanged, only the heading moves.
    torch.testing.assert_close(
        rotvec_to_rotmat(canon[..., :3])[..., 1, :], rotvec_to_rotmat(x[..., :3])[..., 1, :], rtol=0, atol=1e-9
    )
    with pytest.raises(ValueError, match="smpl72"):
        canonical_yaw(torch.zeros(2, 99), get_representation("h36m99"))


@pytest.mark.parametrize("angle", [0.7, -2.0, 3.1])
def test_forecast_is_heading_equivariant(robust_checkpoint, angle):
    p = Predictor.load(robust_checkpoint, range_check=False)
    assert p.canonical_yaw
    x = torch.as_tensor(_random_rotvecs(4 * 12 * 24, 6, 0.5)).reshape(4, 12, 72).float()
    turn = torch.full((4,), angle)

    def gap(predictor: Predictor) -> float:
        of_turned = predictor.predict_features(rotate_yaw(x, turn, SMPL), 8)
        turned = rotate_yaw(predictor.predict_features(x, 8), turn, SMPL)
        return float(
            (rotvec_to_rotmat(of_turned.reshape(4, 8, 24, 3)) - rotvec_to_rotmat(turned.reshape(4, 8, 24, 3)))
            .abs()
            .max()
        )

    assert gap(p) < 1e-4
    # The same network fed the inputs as they come is far from equivariant (0.07-0.48 measured).
    assert gap(Predictor(p.model, p.mean, p.std, hold_dims=p.hold_dims, range_check=False)) > 1e-2


# --- the out-of-range check ---------------------------------------------------------------------
def _real_test_windows(frames: int = 50) -> torch.Tensor:
    """(N, frames, 72): the first ``frames`` frames of each test sequence of the bundled store."""
    with Store(CMU_SMPL) as s:
        return torch.stack(
            [torch.as_tensor(s.features(n)[:frames]) for n in s.split("test") if s.num_frames(n) >= frames]
        )


def _shuffled(real: torch.Tensor) -> torch.Tensor:
    """(N, T, 72) with joints 1..21 permuted among themselves (the same permutation every frame)."""
    perm = torch.randperm(21, generator=torch.Generator().manual_seed(0)) + 1
    poses = real.reshape(*real.shape[:2], 24, 3).clone()
    poses[:, :, 1:22] = poses[:, :, perm]
    return poses.reshape(real.shape)


def test_range_check_passes_real_test_motion():
    import yaml

    from shapecast.body.pose_prior import BUNDLED_POSE_PRIOR

    fitted_on = yaml.safe_load(BUNDLED_POSE_PRIOR.with_suffix(".yaml").read_text())["frames"]
    with Store(CMU_SMPL) as s:
        train_frames = sum(s.num_frames(n) for n in s.sequence_names("train"))
    if train_frames != fitted_on:
        pytest.skip(
            f"the bundled pose prior was fitted on {fitted_on} train frames, the sample store now has "
            f"{train_frames}: refit it (make pose-prior) before calibrating against it"
        )
    p = Predictor.load()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # real motion: no warning
        p.predict_features(_real_test_windows(p.past_frames), 10)
    assert not p.last_range_check.flagged.any() and (p.last_range_check.weight == 0).all()


def test_range_check_flags_shuffled_joints_and_falls_back_towards_zero_velocity():
    # A model without the physics floor falls back towards zero-velocity (with it: towards its
    # damped extrapolation, tests/test_physics_floor.py).
    p = without_the_floor("dct_mlp")
    shuffled = _shuffled(_real_test_windows(p.past_frames))
    with pytest.warns(UserWarning, match="outside the pose prior's range"):
        fallback = p.predict_features(shuffled, 10)
    check = p.last_range_check
    assert check.flagged.all() and (check.weight > 0).all() and "zero-velocity" in check.note()
    p.range_check = False
    raw = p.predict_features(shuffled, 10)
    assert p.last_range_check is None

    def to_hold(f: torch.Tensor) -> torch.Tensor:  # (N,) mean rotation-matrix distance to the last observed pose
        pose = rotvec_to_rotmat(f.reshape(*f.shape[:2], 24, 3))
        return (pose - rotvec_to_rotmat(shuffled[:, -1].reshape(-1, 1, 24, 3))).norm(dim=(-1, -2)).mean((1, 2))

    assert (to_hold(fallback) < to_hold(raw)).all()
    assert (to_hold(fallback)[torch.as_tensor(check.weight) >= 1] < 1e-5).all()  # far out of range: zero-velocity


def test_predict_cli_prints_the_range_note(tmp_path, run_cli):
    from shapecast import Motion

    shuffled = _shuffled(_real_test_windows(60)[:1])[0].numpy()
    Motion(poses=shuffled, fps=25.0, source="shuffled").save(tmp_path / "in.npz")
    code, out = run_cli(["predict", "-i", tmp_path / "in.npz", "-o", tmp_path / "out.npz", "-n", "5"])
    assert code == 0 and "note:" in out and "the damped extrapolation" in out  # the bundled model's floor
    code, out = run_cli(
        ["predict", "-i", tmp_path / "in.npz", "-o", tmp_path / "out2.npz", "-n", "5", "--no-range-check"]
    )
    assert code == 0 and "note:" not in out


# --- canonical inputs ---------------------------------------------------------------------------
def _twisted(poses: np.ndarray, seed: int) -> np.ndarray:
    """(T, 24, 3) poses with every limb joint turned about its own bone (hips, knees, shoulders,
    elbows): other local rotations, the same joint positions, as another rig or fit would give."""
    from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS, smpl_skeleton

    sk = smpl_skeleton()
    rng = np.random.default_rng(seed)
    local = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(*poses.shape[:2], 3, 3)
    for name in (
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
    ):
        k = SMPL_JOINT_NAMES.index(name)
        child = SMPL_PARENTS.index(k)
        axis = sk.offsets_m[child] / np.linalg.norm(sk.offsets_m[child])
        twist = Rotation.from_rotvec(axis * rng.uniform(-1.0, 1.0)).as_matrix()
        local[:, k] = local[:, k] @ twist  # turns the bone about itself: the child stays put...
        for c in [c for c, p in enumerate(SMPL_PARENTS) if p == k]:
            local[:, c] = twist.T @ local[:, c]  # ...and the child's own rotation is undone in its frame
    return Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(poses.shape).astype(np.float32)


def test_canonical_inputs_make_the_forecast_independent_of_bone_twist():
    """A model trained on canonical poses forecasts the same joint positions from a motion whose
    limbs carry other twists (another rig's, a fit's), and its forecast starts where that input ends."""
    from shapecast.body.smpl import smpl_joints_m
    from shapecast.models import build_model
    from shapecast.retarget.core import canonical_smpl_poses

    with Store(CMU_SMPL) as s:
        name = s.split("test")[0]
        poses = canonical_smpl_poses(s.features(name)[:50].reshape(50, 24, 3))
    torch.manual_seed(0)
    model = build_model(
        "martinez", input_dim=72, past_frames=50, hidden_size=32
    )  # random weights: a non-trivial forecaster
    predictor = Predictor(model, torch.zeros(72), torch.ones(72), canonical_smpl=True, range_check=False, device="cpu")
    twisted = _twisted(poses, 4)
    a = predictor.predict_features(poses.reshape(50, 72), 10)
    b = predictor.predict_features(twisted.reshape(50, 72), 10)
    ja = smpl_joints_m(torch.as_tensor(a.reshape(1, 10, 24, 3)))
    jb = smpl_joints_m(torch.as_tensor(b.reshape(1, 10, 24, 3)))
    assert float((ja - jb).norm(dim=-1).max()) < 1e-4
    assert not np.allclose(a, b, atol=1e-3)  # ... in the twisted input's own rotations
    plain = Predictor(model, torch.zeros(72), torch.ones(72), range_check=False, device="cpu")
    jc = smpl_joints_m(torch.as_tensor(plain.predict_features(twisted.reshape(50, 72), 10).reshape(1, 10, 24, 3)))
    assert float((ja - jc).norm(dim=-1).max()) > 1e-2  # without canonical inputs the twist changes the forecast
