"""Every registered model behind one interface: shapes, rollout, baselines, parts against references."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import torch

from shapecast.models import available_models, build_model
from shapecast.models.base import weighted_mse
from shapecast.models.dct_mlp import dct_matrix, grouped_l2

TINY = {
    "zero_velocity": {},
    "constant_velocity": {},
    "damped_velocity": {},
    "martinez": dict(hidden_size=32),
    "simple_residual": dict(hidden_size=32, num_layers=1, future_frames=4),
    "srivastava": dict(hidden_size=32, num_layers=1, future_frames=4),
    "erd": dict(hidden_size=32, num_layers=1, future_frames=4),
    "erd_residual": dict(hidden_size=32, num_layers=1, future_frames=4),
    "dct_mlp": dict(num_blocks=2, output_frames=4),
    # The diversity term trades reconstruction for spread: off here, where one batch is to be fitted.
    "sampler": dict(
        hidden=32,
        encoder_blocks=1,
        decoder_blocks=1,
        past_coefficients=4,
        dct_coefficients=4,
        future_frames=4,
        latent_dim=4,
        train_samples=3,
        diversity_weight=0.0,
    ),
}
TRAINABLE = [n for n in TINY if n not in ("zero_velocity", "constant_velocity", "damped_velocity")]
REPRESENTATION = {72: "smpl72", 99: "h36m99", 117: "cmu117"}


def test_every_registered_model_is_covered():
    assert sorted(TINY) == available_models()


@pytest.mark.parametrize("name", sorted(TINY))
@pytest.mark.parametrize("dim", [72, 99, 117])
@pytest.mark.parametrize("frames", [1, 4, 11])
def test_output_shape_any_representation_and_horizon(name, dim, frames):
    torch.manual_seed(0)
    model = build_model(name, input_dim=dim, past_frames=8, representation=REPRESENTATION[dim], **TINY[name])
    past = torch.randn(3, 10, dim)  # longer than past_frames: the model crops
    out = model(past, frames)
    assert out.shape == (3, frames, dim)
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("name", ["dct_mlp", "simple_residual", "erd_residual", "srivastava"])
def test_rollout_past_native_length_feeds_predictions_back(name):
    torch.manual_seed(0)
    model = build_model(name, input_dim=12, past_frames=8, **TINY[name]).eval()
    past = torch.randn(2, 8, 12)
    with torch.no_grad():
        long = model(past, 10)  # native chunk is 4 frames: 4 + 4 + 2
        first = model(past, 4)
        second = model(torch.cat([past, first], 1)[:, -8:], 4)
    torch.testing.assert_close(long[:, :4], first)
    torch.testing.assert_close(long[:, 4:8], second)


def test_too_few_observed_frames_is_an_error():
    model = build_model("dct_mlp", input_dim=12, past_frames=8, num_blocks=1, output_frames=4)
    with pytest.raises(ValueError, match="needs 8 observed frames"):
        model(torch.randn(1, 5, 12), 3)


def test_zero_velocity_repeats_the_last_frame():
    past = torch.randn(2, 5, 6)
    out = build_model("zero_velocity", input_dim=6)(past, 3)
    assert torch.equal(out, past[:, -1:].repeat(1, 3, 1))


def test_constant_velocity_extrapolates_linearly():
    # x_t = a + b t exactly: the baseline continues the line.
    t = torch.arange(6.0)[None, :, None]
    a, b = torch.tensor([0.5, -1.0, 2.0]), torch.tensor([0.1, 0.2, -0.3])
    line = a + b * t
    out = build_model("constant_velocity", input_dim=3)(line, 4)
    expected = a + b * torch.arange(6.0, 10.0)[None, :, None]
    torch.testing.assert_close(out, expected)


def test_dct_matrix_matches_scipy():
    x = np.random.default_rng(0).standard_normal((50, 7))
    ours = dct_matrix(50, torch.float64).numpy() @ x
    np.testing.assert_allclose(ours, scipy.fft.dct(x, type=2, norm="ortho", axis=0), atol=1e-12)
    m = dct_matrix(16, torch.float64)
    torch.testing.assert_close(m @ m.T, torch.eye(16, dtype=torch.float64))


def test_dct_mlp_starts_as_zero_velocity_and_has_simlpe_size():
    # siMLPe initialises the temporal and output FCs near zero: the first prediction is the last frame.
    model = build_model("dct_mlp", input_dim=66, past_frames=50, num_blocks=48, output_frames=10)
    past = torch.randn(2, 50, 66)
    with torch.no_grad():
        out = model(past, 25)
    torch.testing.assert_close(out, past[:, -1:].expand(-1, 25, -1), atol=1e-5, rtol=0)
    # siMLPe (Guo et al. 2023) on H3.6M (22 joints x 3) has 0.14M parameters.
    n = sum(p.numel() for p in model.parameters())
    assert 0.13e6 < n < 0.15e6


def test_martinez_residual_with_zero_readout_is_zero_velocity_and_uses_actions():
    model = build_model("martinez", input_dim=6, past_frames=5, hidden_size=8, num_actions=3)
    torch.nn.init.zeros_(model.readout.weight)
    torch.nn.init.zeros_(model.readout.bias)
    past = torch.randn(2, 5, 6)
    with pytest.raises(ValueError, match="action"):
        model(past, 3)
    out = model(past, 3, torch.tensor([0, 2]))
    torch.testing.assert_close(out, past[:, -1:].expand(-1, 3, -1))
    torch.nn.init.normal_(model.readout.weight)
    a = model(past, 3, torch.tensor([0, 0]))
    b = model(past, 3, torch.tensor([1, 1]))
    assert not torch.allclose(a, b)


@pytest.mark.parametrize("carry", [1.0, 0.5])
def test_martinez_velocity_carry_with_zero_readout_decays_the_last_velocity(carry):
    """With the readout at zero the forecast is the velocity prior alone: constant velocity for
    carry 1, a velocity halving every frame for 0.5 (hand-derived: step k moves v * carry^k)."""
    model = build_model("martinez", input_dim=6, past_frames=5, hidden_size=8, velocity_carry=carry)
    torch.nn.init.zeros_(model.readout.weight)
    torch.nn.init.zeros_(model.readout.bias)
    past = torch.randn(2, 5, 6)
    v = past[:, -1] - past[:, -2]
    expected = torch.stack([past[:, -1] + v * sum(carry**j for j in range(1, k + 1)) for k in range(1, 5)], dim=1)
    torch.testing.assert_close(model(past, 4), expected)


def test_martinez_published_size():
    # 1 GRU layer of 1024 on H3.6M's 99 values (+ 15 action one-hot, MA).
    model = build_model("martinez", input_dim=99, past_frames=50, num_actions=15)
    gru = 3 * (1024 * (99 + 15) + 1024 * 1024 + 2 * 1024)
    assert sum(p.numel() for p in model.parameters()) == gru + 1024 * 99 + 99


@pytest.mark.parametrize("input_type", ["hidden", "repeated"])
def test_full_sequence_networks_see_the_input_type(input_type):
    # simple_residual adds its input: with a zero readout the output IS the full input sequence.
    model = build_model(
        "simple_residual",
        input_dim=3,
        past_frames=4,
        hidden_size=4,
        num_layers=1,
        future_frames=2,
        input_type=input_type,
    )
    torch.nn.init.zeros_(model.readout.weight)
    torch.nn.init.zeros_(model.readout.bias)
    past = torch.arange(1.0, 13.0).reshape(1, 4, 3)
    full = model.full_output(past, 2)
    assert torch.equal(full[:, :4], past)
    expected = torch.zeros(1, 2, 3) if input_type == "hidden" else past[:, -1:].repeat(1, 2, 1)
    assert torch.equal(full[:, 4:], expected)
    with pytest.raises(ValueError, match="input_type"):
        build_model("erd", input_dim=3, input_type="noise")


def test_srivastava_loss_adds_reconstruction():
    torch.manual_seed(0)
    model = build_model("srivastava", input_dim=6, past_frames=5, **TINY["srivastava"])
    past, future = torch.randn(2, 5, 6), torch.randn(2, 4, 6)
    total, terms = model.loss(past, future)
    torch.testing.assert_close(total, terms["mse"] + terms["mse_reconstruction"])
    assert model.reconstruct(past, None).shape == past.shape


def test_weighted_mse_ignores_zero_weight_columns():
    pred, target = torch.zeros(2, 3, 4), torch.zeros(2, 3, 4)
    target[..., 0] = 100.0  # only in an ignored column
    target[..., 1] = 2.0
    w = torch.tensor([0.0, 1.0, 1.0, 1.0])
    torch.testing.assert_close(weighted_mse(pred, target, w), torch.tensor(4.0 / 3.0))


def test_grouped_l2_is_mean_per_joint_distance():
    diff = torch.zeros(1, 2, 6)
    diff[0, 0, :3] = torch.tensor([3.0, 4.0, 0.0])  # joint 0, frame 0: distance 5
    diff[0, 1, 3:] = torch.tensor([0.0, 0.0, 2.0])  # joint 1, frame 1: distance 2
    assert float(grouped_l2(diff)) == pytest.approx(7.0 / 4)
    # Joint 0 ignored: only joint 1's two frames remain.
    assert float(grouped_l2(diff, torch.tensor([0.0, 0, 0, 1, 1, 1]))) == pytest.approx(1.0)


def test_unknown_setting_is_rejected():
    with pytest.raises(ValueError, match="unknown settings"):
        build_model("martinez", input_dim=6, hiden_size=3)
    with pytest.raises(ValueError, match="unknown model"):
        build_model("transformer9000")


@pytest.mark.parametrize("name", TRAINABLE)
def test_every_trainable_model_overfits_one_small_batch(name):
    torch.manual_seed(0)
    x = torch.randn(4, 12, 12).cumsum(1) * 0.3  # random walks: zero-velocity is far off
    past, future = x[:, :8], x[:, 8:]
    model = build_model(name, input_dim=12, past_frames=8, **TINY[name])
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    first = None
    for _ in range(200):
        loss, _ = model.loss(past, future)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = first if first is not None else float(loss.detach())
    with torch.no_grad():
        err = float(((model(past, 4) - future) ** 2).mean())
    zero_velocity = float(((past[:, -1:] - future) ** 2).mean())
    assert float(loss.detach()) < 0.1 * first
    assert err < 0.1 * zero_velocity


@pytest.mark.parametrize("name", TRAINABLE)
def test_relative_input_sees_motion_not_posture(name):
    """relative_input: shifting every observed frame by the same offset shifts the forecast by it
    (the network reads frames relative to the last one); without it the forecast changes otherwise.
    The training loss is shift-invariant too (the full-sequence losses included)."""
    torch.manual_seed(0)
    settings = {
        **TINY[name],
        **({"init_gain": 1.0} if name == "dct_mlp" else {}),
    }  # siMLPe's near-zero init is zero-velocity
    model = build_model(name, input_dim=72, past_frames=8, relative_input=True, **settings).eval()
    past, future = torch.randn(3, 8, 72), torch.randn(3, 4, 72)
    shift = torch.randn(1, 1, 72)
    with torch.no_grad():
        assert torch.allclose(model(past + shift, 11), model(past, 11) + shift, atol=1e-5)
        losses = [
            (torch.manual_seed(1), model.loss(p, f)[0])[1] for p, f in ((past + shift, future + shift), (past, future))
        ]  # a sampler's codes alike
        assert torch.allclose(*losses, atol=1e-5)
        plain = build_model(name, input_dim=72, past_frames=8, **settings).eval()
        plain.load_state_dict(model.state_dict())
        assert not torch.allclose(plain(past + shift, 4), plain(past, 4) + shift, atol=1e-3)
