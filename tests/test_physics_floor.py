"""The physics floor (``shapecast.models.floor``, ``model.physics_floor``) and the damped-velocity
baseline: hand-computed extrapolations, the floor under every model, its fit, its training, the
range check's fallback towards it, and checkpoints from before it."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from models_synthetic import write_synthetic_store

from shapecast.data.store import Store
from shapecast.forecast.checkpoint import load_checkpoint, save_checkpoint
from shapecast.forecast.predictor import Predictor, bundled_checkpoint, damped_velocity_predictor
from shapecast.models import available_models, build_model, model_class
from shapecast.models.floor import damping_steps, fit_steps, floor_layout
from shapecast.sample_data import CMU_SMPL
from shapecast.training.config import TrainConfig
from shapecast.training.trainer import train

AXIS = torch.tensor([0.3, -0.5, 0.8]) / math.sqrt(0.98)


def _spin(first: float, speed: float, frames: int, joint: int = 4, dim: int = 72, start: int = 0) -> torch.Tensor:
    """(1, frames, dim): joint ``joint``'s rotation about AXIS at constant angular speed (rad per
    frame) from angle ``first``; every other column 0 (the rest pose)."""
    x = torch.zeros(1, frames, dim)
    angles = first + speed * torch.arange(frames, dtype=torch.float64)
    x[0, :, start + 3 * joint : start + 3 * joint + 3] = (angles[:, None] * AXIS.double()).float()
    return x


def _expected_angles(last: float, speed: float, d: float, frames: int) -> torch.Tensor:
    """The k-th predicted angle of a constant spin damped by d per frame: last + w (d + ... + d^k)."""
    return torch.tensor(
        [last + speed * sum(d**i for i in range(1, k + 1)) for k in range(1, frames + 1)], dtype=torch.float64
    )


def _zero_residual(model) -> None:
    """Each network's readout at zero: its own forecast is then the last frame it is given."""
    for name in ("fc_out", "readout"):
        layer = getattr(model, name, None)
        if layer is not None:
            torch.nn.init.zeros_(layer.weight)
            torch.nn.init.zeros_(layer.bias)


@pytest.mark.parametrize(
    "name, settings",
    [
        ("damped_velocity", {}),
        ("dct_mlp", dict(num_blocks=2, output_frames=4)),  # 4-frame chunks: 10 frames are three passes
        ("martinez", dict(hidden_size=8)),
        ("simple_residual", dict(hidden_size=8, num_layers=1, future_frames=4)),
    ],
)
def test_with_the_residual_zeroed_the_forecast_is_the_damped_extrapolation(name, settings):
    """A joint spinning about a fixed axis at w rad per frame, damping d: the k-th predicted angle
    is last + w (d + d^2 + ... + d^k) about the same axis; the still joints stay still."""
    w, d, frames = 0.1, 0.7, 10
    past = _spin(0.4, w, 8)
    model = build_model(
        name, input_dim=72, past_frames=8, representation="smpl72", physics_floor=True, floor_frames=6, **settings
    )
    model.floor.set_steps(damping_steps(d, 6, 24))
    _zero_residual(model)
    with torch.no_grad():
        out = model(past, frames)  # frames past floor_frames keep the last factor, d^6
    expected = _expected_angles(0.4 + 7 * w, w, d, 6)
    expected = torch.cat([expected, expected[-1] + w * d**6 * torch.arange(1, frames - 5)])
    rot = out[0, :, 12:15].double()
    torch.testing.assert_close(rot.norm(dim=-1), expected, atol=2e-6, rtol=0)
    torch.testing.assert_close(rot / rot.norm(dim=-1, keepdim=True), AXIS.double().expand(frames, 3), atol=1e-5, rtol=0)
    assert out[..., :12].abs().max() == 0 and out[..., 15:].abs().max() == 0


def test_translation_and_joint_positions_are_extrapolated_linearly():
    """h36m99's root translation and a position layout's joints: p_t + (d + ... + d^k) (p_t - p_{t-1})."""
    d = 0.5
    for rep, dim in (("h36m99", 99), ("h36m_joints66", 66)):
        torch.manual_seed(0)
        past = torch.randn(2, 4, dim) * 0.1
        model = build_model("damped_velocity", input_dim=dim, representation=rep)
        model.floor.set_steps(damping_steps(d, 25, floor_layout(rep).groups))
        out = model(past, 5)
        cols = list(range(3)) if rep == "h36m99" else list(range(dim))
        s = torch.tensor([sum(d**i for i in range(1, k + 1)) for k in range(1, 6)])[None, :, None]
        v = past[:, -1:, cols] - past[:, -2:-1, cols]
        torch.testing.assert_close(out[..., cols], past[:, -1:, cols] + s * v)


def test_an_exp_map_past_pi_stays_in_its_chart():
    """h36m99 stores exponential maps of any angle: a joint at 3.6 rad turning on goes on from 3.6
    along its axis, not from its equivalent 3.6 - 2 pi about the opposite one."""
    past = _spin(3.4, 0.1, 3, joint=2, dim=99, start=3)
    model = build_model("damped_velocity", input_dim=99, representation="h36m99")
    model.floor.set_steps(damping_steps(0.5, 25, floor_layout("h36m99").groups))
    out = model(past, 3)
    torch.testing.assert_close(
        out[0, :, 9:12], (_expected_angles(3.6, 0.1, 0.5, 3)[:, None] * AXIS.double()).float(), atol=1e-5, rtol=0
    )


@pytest.mark.parametrize("name", [n for n in available_models() if model_class(n).trainable])
def test_every_trainable_model_stands_on_the_floor_and_learns_its_damping(name):
    from test_models_interface import TINY

    torch.manual_seed(0)
    model = build_model(name, input_dim=72, past_frames=8, representation="smpl72", physics_floor=True, **TINY[name])
    past, future = torch.randn(3, 8, 72) * 0.3, torch.randn(3, 4, 72) * 0.3
    assert model(past, 11).shape == (3, 11, 72)
    loss, _ = model.loss(past, future)
    loss.backward()
    assert model.floor.step_atanh.grad is not None and model.floor.step_atanh.grad[:4].abs().sum() > 0
    if model.stochastic:
        assert model.sample(past, 6, 2).shape == (3, 2, 6, 72)


def test_the_floor_needs_the_representation():
    with pytest.raises(ValueError, match="representation"):
        build_model("dct_mlp", input_dim=72, physics_floor=True)
    with pytest.raises(ValueError, match="72 values"):
        build_model("dct_mlp", input_dim=99, representation="smpl72", physics_floor=True)


def test_fit_recovers_a_known_damping():
    """Motion whose every step is d times the one before (a spin about a fixed axis, a translation
    on a line): the fitted step factors are d^k at every predicted frame."""
    d, frames = 0.8, 6
    sequences = []
    for first, speed in ((0.2, 0.3), (-0.5, 0.1), (1.0, -0.2)):
        angle = first + speed * np.cumsum(d ** np.arange(40))
        x = torch.zeros(40, 99, dtype=torch.float64)
        x[:, 9:12] = torch.as_tensor(angle)[:, None] * AXIS.double()
        x[:, 0:3] = torch.as_tensor(angle)[:, None] * torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
        sequences.append(x)
    steps = fit_steps(sequences, "h36m99", frames)
    expected = torch.tensor(d ** np.arange(1, frames + 1), dtype=torch.float32)
    layout = floor_layout("h36m99")
    translation = layout.rotation[1]  # the linear groups come after the rotations
    torch.testing.assert_close(steps[:, 2], expected, atol=1e-5, rtol=0)  # joint 2 (columns 9:12)
    torch.testing.assert_close(steps[:, translation], expected, atol=1e-5, rtol=0)
    assert steps[:, 0].abs().max() == 0  # the root never turns: zero-velocity


def test_the_damped_baseline_is_fitted_on_the_train_split():
    p = damped_velocity_predictor(CMU_SMPL)
    with Store(CMU_SMPL) as s:
        sequences = [torch.as_tensor(s.features(n)) for n in s.split("train")]
    torch.testing.assert_close(
        p.model.floor.steps, fit_steps(sequences, "smpl72", 25).clamp(-0.999, 0.999), atol=1e-6, rtol=0
    )
    assert "cmu_smpl.h5:train" in p.source and not p.model.trainable
    with pytest.raises(Exception, match="no split 'val'"):
        damped_velocity_predictor(CMU_SMPL, split="val")


@pytest.fixture(scope="module")
def floor_run(tmp_path_factory):
    store = write_synthetic_store(tmp_path_factory.mktemp("floor") / "s.h5")
    out = tmp_path_factory.mktemp("floor_run")
    cfg = TrainConfig.from_dict(
        {
            "model": {"name": "dct_mlp", "num_blocks": 2, "output_frames": 5, "physics_floor": True, "floor_frames": 5},
            "data": {"store": str(store), "past_frames": 10, "future_frames": 5},
            "optim": {"iterations": 6, "batch_size": 8, "lr": 3e-3},
            "eval": {"every": 6, "windows": 8, "future_frames": 5},
            "run": {"out_dir": str(out), "progress": False, "num_threads": 1, "seed": 1},
        }
    )
    return store, out, cfg


def test_training_starts_from_the_fitted_floor_and_learns_it(floor_run):
    from shapecast.data.windows import WindowDataset

    store, out, cfg = floor_run
    frozen = TrainConfig.from_dict(
        {
            **cfg.to_dict(),
            "optim": {**cfg.to_dict()["optim"], "lr": 0.0},
            "run": {**cfg.to_dict()["run"], "out_dir": str(out / "start")},
        }
    )
    train(frozen, max_steps=1)  # lr 0: the checkpoint holds the start
    first = load_checkpoint(out / "start" / "last.pt")
    with Store(store) as s:
        fitted = fit_steps(WindowDataset(s, "train", 10, 5).raw_sequences(), "smpl72", 5)
    torch.testing.assert_close(torch.tanh(first["model"]["state"]["floor.step_atanh"]), fitted, atol=1e-6, rtol=0)
    torch.testing.assert_close(first["model"]["state"]["floor.std"], first["stats"]["std"])
    assert first["train_config"]["model"]["representation"] == "smpl72"
    train(cfg)
    last = load_checkpoint(out / "last.pt")
    assert not torch.equal(last["model"]["state"]["floor.step_atanh"], first["model"]["state"]["floor.step_atanh"])
    p = Predictor.load(out / "last.pt", device="cpu")
    assert p.model.floor is not None and p.predict_features(np.zeros((12, 72), np.float32), 7).shape == (7, 72)


def test_a_checkpoint_from_before_the_floor_loads_without_it(tmp_path):
    """A checkpoint written before the switch (the bundled ones rewritten as they were then: no
    floor keys in the config, no floor parameters): the switch is off and the weights load exactly."""
    for name in ("dct_mlp", "martinez"):
        ckpt = load_checkpoint(bundled_checkpoint(name))
        assert ckpt["model"]["config"]["physics_floor"]  # the bundled recipes stand on the floor
        for key in ("physics_floor", "floor_frames", "representation"):
            del ckpt["model"]["config"][key]
        ckpt["model"]["state"] = {k: v for k, v in ckpt["model"]["state"].items() if not k.startswith("floor.")}
        old = tmp_path / f"{name}.pt"
        save_checkpoint(old, {k: v for k, v in ckpt.items() if k not in ("format", "version", "package_version")})
        p = Predictor.load(old, device="cpu")
        assert p.model.floor is None and not p.model.config.physics_floor
        assert set(p.model.state_dict()) == set(ckpt["model"]["state"])


def _shuffled_real_windows(frames: int) -> torch.Tensor:
    """Real test windows with joints 1-21 permuted among themselves: far outside the pose prior."""
    with Store(CMU_SMPL) as s:
        wins = [
            s.features(n)[i : i + frames] for n in s.split("test") for i in range(0, s.num_frames(n) - frames + 1, 40)
        ][:16]
    x = torch.as_tensor(np.stack(wins)).reshape(len(wins), frames, 24, 3).clone()
    x[:, :, 1:22] = x[:, :, torch.randperm(21, generator=torch.Generator().manual_seed(0)) + 1]
    return x.reshape(len(wins), frames, 72)


def test_the_range_check_falls_back_towards_the_damped_extrapolation():
    torch.manual_seed(0)
    model = build_model(
        "dct_mlp",
        input_dim=72,
        past_frames=20,
        num_blocks=2,
        output_frames=10,
        init_gain=1.0,
        representation="smpl72",
        physics_floor=True,
    )
    model.floor.set_steps(damping_steps(0.8, 25, 24))
    past = _shuffled_real_windows(20)
    checked = Predictor(model, torch.zeros(72), torch.ones(72), device="cpu", range_check=True)
    with pytest.warns(UserWarning, match="towards the damped extrapolation"):
        fallback = checked.predict_features(past, 10)
    weight = torch.as_tensor(checked.last_range_check.weight)
    assert (weight > 0).all()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = Predictor(model, torch.zeros(72), torch.ones(72), device="cpu", range_check=False).predict_features(
            past, 10
        )
        extrapolation = model.floor.extrapolate(past, 10)
    far = lambda f: (f - extrapolation).norm(dim=-1).mean(-1)  # noqa: E731  (B,)
    assert (far(fallback) < far(raw)).all()
    assert far(fallback)[weight >= 1].max() < 1e-4 and (weight >= 1).any()  # far out of range: the extrapolation itself
