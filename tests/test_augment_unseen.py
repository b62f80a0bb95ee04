"""Training for motion from elsewhere (docs/models.md, "Robust inputs and augmentation"): body
shapes drawn around the data's, other capture rates, noisy observed frames. Each changes the
training windows as specified, and none touches the validation windows or the evaluation data."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from models_synthetic import write_synthetic_store

from shapecast.body.smpl import smpl_skeleton
from shapecast.data.augment import Augmentation, blend_frames, capture_rate_positions, rotation_noise, sample_frames
from shapecast.data.representation import get_representation
from shapecast.data.resample import resample_features
from shapecast.data.windows import WindowBatchSampler, WindowDataset
from shapecast.evaluation.evaluate import load_eval_data
from shapecast.geometry.rotations import quat_conjugate, quat_product, quat_to_rotvec, rotvec_to_quat
from shapecast.training.config import TrainConfig
from shapecast.training.data import load_train_data

SMPL = get_representation("smpl72")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_synthetic_store(tmp_path_factory.mktemp("unseen") / "s.h5")


def _batch(store, augment: Augmentation, size: int = 256, step: int = 0) -> dict[str, torch.Tensor]:
    ds = WindowDataset(store, "train", 10, 5, augment=augment, normalise=False, seed=3)
    return WindowBatchSampler(ds, size, 3).batch(step)


def _angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle pairs -> (...) degrees of a^-1 b."""
    return torch.rad2deg(
        quat_to_rotvec(quat_product(quat_conjugate(rotvec_to_quat(a.double())), rotvec_to_quat(b.double()))).norm(
            dim=-1
        )
    )


def test_body_shapes_are_drawn_around_the_sequences_and_change_the_bone_lengths(store):
    plain = _batch(store, Augmentation(), 2048)
    drawn = _batch(store, Augmentation(betas_spread=0.5), 2048)
    assert torch.equal(plain["past"], drawn["past"]) and torch.equal(
        plain["future"], drawn["future"]
    )  # the same windows
    offsets = drawn["betas"] - plain["betas"]  # the store's betas are 0
    assert abs(float(offsets.mean())) < 0.02 and abs(float(offsets.std()) - 0.5) < 0.02
    bones = lambda b: np.linalg.norm(smpl_skeleton(b).offsets_m[1:], axis=-1)  # noqa: E731
    lengths = np.stack([bones(b) for b in drawn["betas"][:32].numpy()])
    assert np.abs(lengths - bones(plain["betas"][0].numpy())).max() > 0.01  # centimetres of bone
    assert lengths.std(0).max() > 0.005


def test_a_capture_rate_is_the_round_trip_through_that_rate(store):
    """The positions of a 10 fps capture resampled to 25 fps (first captured frame at the start)
    give what shapecast.data.resample gives for 25 -> 10 -> 25 fps."""
    from shapecast.data.store import Store

    with Store(store) as s:
        x = torch.as_tensor(s.features(s.split("train")[0]))
    t = torch.arange(100, dtype=torch.float64)
    a, b, w = capture_rate_positions(t[None], torch.tensor([10.0]), 25.0, torch.zeros(1))
    ours = blend_frames(sample_frames(x, a[0], SMPL), sample_frames(x, b[0], SMPL), w[0].float(), SMPL)
    reference = resample_features(resample_features(x.numpy(), SMPL, 25.0, 10.0), SMPL, 10.0, 25.0)[:100]
    torch.testing.assert_close(ours, torch.as_tensor(reference), atol=1e-5, rtol=0)
    assert (ours - x[:100]).abs().max() > 3e-3  # the round trip loses what happens between captured frames


def test_windows_at_other_rates_are_resampled_and_the_store_rate_is_kept(store):
    plain = _batch(store, Augmentation())
    same = _batch(store, Augmentation(rates=(25.0, 30.0, 120.0)))
    for key in ("past", "future"):
        torch.testing.assert_close(same[key], plain[key], atol=2e-6, rtol=0)  # at or above the store's rate: the frames
    slow = _batch(store, Augmentation(rates=(8.0,)))
    assert torch.equal(slow["start"], plain["start"]) and torch.isfinite(slow["past"]).all()
    whole = lambda b: torch.cat([b["past"], b["future"]], 1)  # noqa: E731

    def turning(b):  # (B, T - 2): how much each frame's step (R_{t-1}^T R_t, every joint) differs from the one before
        q = rotvec_to_quat(whole(b).reshape(*whole(b).shape[:2], 24, 3).double())
        step = quat_to_rotvec(quat_product(quat_conjugate(q[:, :-1]), q[:, 1:]))
        return step.diff(dim=1).norm(dim=-1).amax(-1)

    # At 8 fps a captured frame every 3.125 store frames: between two of them the motion is one
    # slerp, its steps constant, so where three frames t-1, t, t+1 fall between the same two
    # (a fraction (3.125 - 2) / 3.125 = 0.36 of them) the step does not change.
    assert ((turning(slow) < 1e-5).float().mean(1) > 0.25).all()
    assert (turning(plain) < 1e-5).float().mean() < 0.05
    mixed = _batch(store, Augmentation(rates=(8.0, 25.0)))
    kept = (whole(mixed) - whole(plain)).abs().amax((1, 2)) < 2e-6
    assert 0.3 < float(kept.float().mean()) < 0.7  # about half drawn at each rate


def test_observed_frames_get_noise_of_the_given_rms_angle_and_the_future_none(store):
    plain = _batch(store, Augmentation(), 512)
    noisy = _batch(store, Augmentation(observed_noise_deg=2.0), 512)
    assert torch.equal(noisy["future"], plain["future"])
    angles = _angle_deg(plain["past"].reshape(512, 10, 24, 3), noisy["past"].reshape(512, 10, 24, 3))
    assert abs(float(angles.square().mean().sqrt()) - 2.0) < 0.05
    assert float(angles.min()) > 0  # every joint of every observed frame
    half = _batch(store, Augmentation(observed_noise_deg=2.0, observed_noise_share=0.5), 512)
    turned = _angle_deg(plain["past"].reshape(512, 10, 24, 3), half["past"].reshape(512, 10, 24, 3)).amax((1, 2))
    assert 0.4 < float((turned > 0.01).float().mean()) < 0.6  # about half of the windows, whole
    assert torch.equal(half["past"][turned <= 0.01], plain["past"][turned <= 0.01])
    # The turn is R exp(e): applied in the joint's own frame, its angle is |e| (hand-checked on one).
    r = torch.tensor([[0.0, 0.0, 3.0]])
    g = torch.Generator().manual_seed(0)
    e = torch.randn(1, 3, generator=torch.Generator().manual_seed(0)) * math.radians(10.0) / math.sqrt(3.0)
    torch.testing.assert_close(
        _angle_deg(r, rotation_noise(r, 10.0, g)), torch.rad2deg(e.double().norm(dim=-1)), atol=1e-4, rtol=0
    )  # float32


def test_the_options_leave_validation_and_evaluation_data_untouched(store):
    def config(**data):
        return TrainConfig.from_dict(
            {
                "model": {"name": "dct_mlp"},
                "data": {"store": str(store), "past_frames": 10, "future_frames": 5, **data},
                "eval": {"windows": 16, "future_frames": 5},
            }
        )

    plain = load_train_data(config(), torch.device("cpu"))
    augmented = load_train_data(
        config(betas_spread=1.0, rates=[10.0, 15.0], observed_noise_deg=2.0), torch.device("cpu")
    )
    assert torch.equal(plain.val_windows, augmented.val_windows) and torch.equal(
        plain.val_actions, augmented.val_actions
    )
    assert torch.equal(plain.mean, augmented.mean) and torch.equal(plain.std, augmented.std)
    data = load_eval_data(store, "test")
    assert all(np.array_equal(data.features[n], load_eval_data(store, "test").features[n]) for n in data.features)


def test_bad_options_are_refused(store, tmp_path):
    from shapecast.data.store import StoreWriter
    from shapecast.errors import InputError

    for bad in (
        dict(betas_spread=-1.0),
        dict(rates=()),
        dict(rates=(0.0,)),
        dict(observed_noise_deg=-2.0),
        dict(observed_noise_share=1.5),
    ):
        with pytest.raises(ValueError):
            Augmentation(**bad)
    joints = tmp_path / "joints.h5"
    with StoreWriter(joints, kind="h36m", representation="h36m_joints66", fps=25.0, compression=None) as w:
        w.add(
            "train.a", np.random.default_rng(0).standard_normal((40, 66)).astype(np.float32), split="train", action="a"
        )
        w.finish()
    with pytest.raises(InputError, match="without betas"):
        WindowDataset(joints, "train", 10, 5, augment=Augmentation(betas_spread=1.0))
    with pytest.raises(InputError, match="joint positions"):
        WindowDataset(joints, "train", 10, 5, augment=Augmentation(observed_noise_deg=1.0))
