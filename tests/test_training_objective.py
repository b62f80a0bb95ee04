"""Position-aware training: the FK loss terms, their gradients, and every model training with them."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from models_synthetic import write_synthetic_store

from shapecast.body.smpl import smpl_joints_m
from shapecast.data.representation import get_representation
from shapecast.errors import InputError
from shapecast.models.registry import available_models, model_class
from shapecast.training.config import TrainConfig
from shapecast.training.objective import PositionTerm
from shapecast.training.trainer import train


def _term(rep_name: str, position: float = 1.0, velocity: float = 0.5) -> PositionTerm:
    rep = get_representation(rep_name)
    gen = torch.Generator().manual_seed(0)
    mean = 0.1 * torch.randn(rep.dim, generator=gen, dtype=torch.float64)
    std = 0.2 + torch.rand(rep.dim, generator=gen, dtype=torch.float64)
    return PositionTerm(rep, mean, std, position, velocity).double()


@pytest.mark.parametrize("rep_name", ["smpl72", "h36m99", "cmu117"])
def test_gradient_matches_finite_differences(rep_name):
    term = _term(rep_name)
    dim = term.rep.dim
    gen = torch.Generator().manual_seed(1)
    future = torch.randn(2, 3, dim, generator=gen, dtype=torch.float64)
    last = torch.randn(2, 1, dim, generator=gen, dtype=torch.float64)
    pred = (future + 0.3 * torch.randn(2, 3, dim, generator=gen, dtype=torch.float64)).requires_grad_()
    betas = torch.randn(2, 10, generator=gen, dtype=torch.float64) if rep_name == "smpl72" else None

    def value(p):
        return term(p, future, last, betas)[0]

    value(pred).backward()
    # Central differences along a few random directions (a full Jacobian of 3 x D inputs is slow).
    for _k in range(4):
        direction = torch.randn(pred.shape, generator=gen, dtype=torch.float64)
        eps = 1e-6
        numeric = (value(pred.detach() + eps * direction) - value(pred.detach() - eps * direction)) / (2 * eps)
        analytic = (pred.grad * direction).sum()
        assert float(analytic) == pytest.approx(float(numeric), rel=1e-5, abs=1e-9)


def test_position_term_is_mpjpe_of_the_zero_rooted_joints():
    # Independent reference: SMPL FK of the un-normalised poses with the root rotation zeroed.
    term = _term("smpl72", position=1.0, velocity=0.0)
    gen = torch.Generator().manual_seed(2)
    future, pred = (
        torch.randn(2, 4, 72, generator=gen, dtype=torch.float64),
        torch.randn(2, 4, 72, generator=gen, dtype=torch.float64),
    )
    last = torch.randn(2, 1, 72, generator=gen, dtype=torch.float64)
    betas = torch.randn(2, 10, generator=gen, dtype=torch.float64)

    def joints(x):
        poses = (x * term.std + term.mean).reshape(2, 4, 24, 3).clone()
        poses[..., 0, :] = 0
        return smpl_joints_m(poses, betas)

    expected = (joints(pred) - joints(future)).norm(dim=-1).mean()
    total, parts = term(pred, future, last, betas)
    assert float(total) == pytest.approx(float(expected), rel=1e-9)
    assert float(parts["position_m"]) == pytest.approx(float(expected), rel=1e-9)
    # Global rotation and translation do not count: changing only the root's columns costs nothing.
    shifted = pred.clone()
    shifted[..., :3] += 0.7
    assert float(term(shifted, future, last, betas)[0]) == pytest.approx(float(total), rel=1e-9)


def test_velocity_term_of_a_constant_offset_on_a_held_pose():
    # The truth holds one pose; the prediction holds it offset at one joint: the joints' velocity
    # error is the offset's position error on the first of the T frames and zero after it.
    term = _term("h36m99", position=0.0, velocity=1.0)
    gen = torch.Generator().manual_seed(3)
    pose = torch.randn(1, 1, 99, generator=gen, dtype=torch.float64)
    future, last = pose.expand(1, 5, 99), pose
    offset = torch.zeros(99, dtype=torch.float64)
    offset[6:9] = 0.4  # the right hip: the whole leg moves
    pred = future + offset / term.std
    with torch.no_grad():
        first = (term.joints_m(pred[:, :1]) - term.joints_m(pose)).norm(dim=-1).mean()
    total, parts = term(pred, future, last)
    assert float(first) > 0.005
    assert float(total) == pytest.approx(float(first) / 5, rel=1e-9)
    assert float(parts["position_m"]) == pytest.approx(float(first), rel=1e-9)


def test_early_frames_power_weighs_frame_k_by_k_to_the_minus_p():
    # Hand-derived: an error only on predicted frame k of T costs w_k e_k / T, w = k^-p / mean(k^-p).
    rep = get_representation("h36m99")
    mean, std = torch.zeros(rep.dim, dtype=torch.float64), torch.ones(rep.dim, dtype=torch.float64)
    plain = PositionTerm(rep, mean, std, 1.0, 0.0).double()
    early = PositionTerm(rep, mean, std, 1.0, 0.0, early_frames_power=1.0).double()
    gen = torch.Generator().manual_seed(4)
    future = torch.randn(1, 4, rep.dim, generator=gen, dtype=torch.float64)
    last = future[:, :1]
    weights = torch.tensor([1, 1 / 2, 1 / 3, 1 / 4], dtype=torch.float64)
    weights = weights / weights.mean()
    for k in (0, 3):
        pred = future.clone()
        pred[:, k, 6:9] += 0.4
        value = float(plain(pred, future, last)[0])
        assert value > 1e-3
        assert float(early(pred, future, last)[0]) == pytest.approx(float(weights[k]) * value, rel=1e-9)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_synthetic_store(tmp_path_factory.mktemp("store") / "synthetic.h5")


def _config(store: Path, out_dir: Path, name: str, **loss) -> TrainConfig:
    small = {
        "dct_mlp": {"num_blocks": 2, "output_frames": 5},
        "martinez": {"hidden_size": 16},
        "sampler": {"hidden": 16, "latent_dim": 4, "future_frames": 5, "dct_coefficients": 5, "train_samples": 2},
    }.get(name, {"hidden_size": 16, "num_layers": 1, "future_frames": 5})
    return TrainConfig.from_dict(
        {
            "model": {"name": name, **small},
            "data": {"store": str(store), "past_frames": 10, "future_frames": 5},
            "optim": {"iterations": 3, "batch_size": 4, "lr": 1e-3},
            "loss": loss,
            "eval": {"every": 3, "windows": 8, "future_frames": 5},
            "run": {"out_dir": str(out_dir), "progress": False, "log_every": 1, "seed": 0},
        }
    )


@pytest.mark.parametrize("name", [n for n in available_models() if model_class(n).trainable])
def test_every_model_trains_with_the_position_terms(store, tmp_path: Path, name):
    train(_config(store, tmp_path / "with", name, position_weight=10.0, position_velocity_weight=5.0))
    train(_config(store, tmp_path / "without", name))
    rows = list(csv.DictReader((tmp_path / "with" / "train.csv").open()))
    assert len(rows) == 3
    for row in rows:
        position, velocity = float(row["position_m"]), float(row["position_velocity_m"])
        assert 0 < position < 2 and 0 < velocity < 2
        assert float(row["loss"]) > 10 * position + 5 * velocity  # the angle terms are still in
    with_terms = torch.load(tmp_path / "with" / "last.pt", weights_only=True)["model"]["state"]
    without = torch.load(tmp_path / "without" / "last.pt", weights_only=True)["model"]["state"]
    assert any(not torch.equal(with_terms[k], without[k]) for k in with_terms)


def test_bf16_and_compiled_training_runs_and_bad_precision_is_refused(store, tmp_path: Path):
    cfg = _config(store, tmp_path / "fast", "dct_mlp", position_weight=10.0, position_velocity_weight=5.0)
    fast = TrainConfig.from_dict(
        {**cfg.to_dict(), "run": {**cfg.to_dict()["run"], "precision": "bf16", "compile": True}}
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = train(fast)
    # Dynamo's note on the (pure) cached skeleton functions is filtered out for the user.
    assert not [w for w in caught if "lru_cache" in str(w.message)]
    rows = list(csv.DictReader((tmp_path / "fast" / "train.csv").open()))
    assert result.step == 3 and all(np.isfinite(float(r["loss"])) for r in rows)
    # The position terms are computed (in float32, outside the autocast) and logged.
    assert all(0 < float(r["position_m"]) < 2 for r in rows)
    bad = TrainConfig.from_dict(
        {**cfg.to_dict(), "run": {**cfg.to_dict()["run"], "precision": "fp16", "out_dir": str(tmp_path / "bad")}}
    )
    with pytest.raises(InputError, match="run.precision"):
        train(bad)


@pytest.mark.parametrize("native", [False, True])
def test_bf16_on_a_cpu_without_native_bfloat16_warns(store, tmp_path: Path, monkeypatch, native):
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: native)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    cfg = _config(store, tmp_path / "bf16", "dct_mlp")
    bf16 = TrainConfig.from_dict({**cfg.to_dict(), "run": {**cfg.to_dict()["run"], "precision": "bf16"}})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(bf16, max_steps=1)
    emulated = [w for w in caught if "emulated" in str(w.message)]
    assert len(emulated) == (0 if native else 1)
