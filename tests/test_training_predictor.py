"""Predictor and `shapecast predict`; checkpoints are data (weights_only) and bad files fail cleanly."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from models_synthetic import write_synthetic_store

from shapecast import Motion, Predictor
from shapecast.data.motion import SkeletonMotion
from shapecast.errors import InputError
from shapecast.forecast.checkpoint import load_checkpoint
from shapecast.forecast.predictor import BUNDLED, bundled_checkpoint
from shapecast.training.config import TrainConfig
from shapecast.training.trainer import train

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    root = tmp_path_factory.mktemp("pred")
    store = write_synthetic_store(root / "s.h5")
    cfg = TrainConfig.from_dict(
        {
            "model": {"name": "dct_mlp", "num_blocks": 2, "output_frames": 5},
            "data": {"store": str(store), "past_frames": 10, "future_frames": 5},
            "optim": {"iterations": 4, "batch_size": 8},
            "eval": {"every": 4, "windows": 8, "future_frames": 5},
            "run": {"out_dir": str(root / "run"), "progress": False},
        }
    )
    train(cfg)
    return root / "run" / "best.pt"


def _motion(frames=30, fps=25.0, seed=0):
    rng = np.random.default_rng(seed)
    poses = 0.2 * rng.standard_normal((frames, 72)).cumsum(0) / np.sqrt(frames)
    trans = np.stack([np.arange(frames) * 0.04, np.full(frames, 0.9), np.zeros(frames)], 1)
    return Motion(poses=poses, trans=trans, fps=fps, action="walking", source="test")


def test_checkpoint_loads_with_weights_only(checkpoint):
    raw = torch.load(checkpoint, weights_only=True)
    assert raw["format"] == "shapecast-checkpoint" and raw["model"]["name"] == "dct_mlp"
    assert raw["representation"] == "smpl72" and raw["fps"] == 25.0
    assert {"optimizer", "scheduler", "rng", "stats", "train_config", "package_version", "step"} <= set(raw)


def test_predict_appends_frames_and_marks_them(checkpoint):
    p = Predictor.load(checkpoint)
    assert (p.fps, p.past_frames, p.representation) == (25.0, 10, "smpl72")
    m = _motion()
    out = p.predict(m, frames=12)
    assert out.num_frames == 42 and out.predicted_from == 30
    assert np.array_equal(out.poses[:30], m.poses) and np.array_equal(out.trans[:30], m.trans)
    assert out.is_predicted.sum() == 12
    # Root orientation was left out of the loss: it is held at the last observed value.
    assert np.allclose(out.poses[30:, 0], m.poses[-1, 0])
    # Translation continues at the observed velocity (0.04 m per frame along x).
    assert np.allclose(np.diff(out.trans[29:, 0]), 0.04, atol=1e-5)
    # Same numbers through the feature API, numpy in, numpy out.
    feats = p.predict_features(m.poses.reshape(30, 72)[None], 12)
    assert isinstance(feats, np.ndarray) and feats.shape == (1, 12, 72)
    np.testing.assert_allclose(feats[0].reshape(12, 24, 3), out.poses[30:], atol=1e-6)


def test_predict_features_keeps_type_and_validates(checkpoint):
    p = Predictor.load(checkpoint)
    past = torch.randn(3, 15, 72, dtype=torch.float64)
    out = p.predict_features(past, 7)
    assert torch.is_tensor(out) and out.shape == (3, 7, 72) and out.dtype == torch.float64
    with pytest.raises(InputError, match="at least 10 observed frames"):
        p.predict_features(past[:, :5], 7)
    with pytest.raises(InputError, match=r"\(B, T, 72\)"):
        p.predict_features(torch.randn(1, 15, 99), 7)
    bad = past.clone()
    bad[0, -1, 4] = float("nan")
    with pytest.raises(InputError, match="NaN"):
        p.predict_features(bad, 7)


def test_predict_resamples_to_the_model_rate(checkpoint):
    out = Predictor.load(checkpoint).predict(_motion(frames=60, fps=50.0), frames=5)
    assert out.fps == 25.0 and out.predicted_from == 30 and out.num_frames == 35


def test_baselines_from_model():
    zv = Predictor.from_model("zero_velocity")
    m = _motion()
    out = zv.predict(m, 4)
    assert np.array_equal(out.poses[30:], np.repeat(m.poses[-1:], 4, 0))
    cmu = Predictor.from_model("constant_velocity", representation="cmu117", fps=30.0)
    feats = np.cumsum(np.full((5, 117), 0.01, np.float32), 0)
    s = SkeletonMotion(feats, "cmu117", 30.0)
    pred = cmu.predict(s, 3)
    assert pred.predicted_from == 5 and pred.num_frames == 8
    np.testing.assert_allclose(pred.features[5:, 10], [0.06, 0.07, 0.08], atol=1e-6)
    with pytest.raises(InputError, match="predicts cmu117"):
        cmu.predict(m, 3)


def test_foreign_corrupt_and_malicious_checkpoints_are_input_errors(checkpoint, tmp_path):
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(checkpoint.read_bytes()[:2000])
    foreign = tmp_path / "foreign.pt"
    torch.save({"weight": torch.zeros(3)}, foreign)  # a torch file, but not ours
    text = tmp_path / "notes.pt"
    text.write_text("hello")
    marker = tmp_path / "pwned"

    class Exploit:
        def __reduce__(self):
            return (Path.touch, (marker,))

    evil = tmp_path / "evil.pt"
    torch.save({"format": "shapecast-checkpoint", "payload": Exploit()}, evil)
    for path, message in [
        (truncated, "truncated"),
        (foreign, "no 'format"),
        (text, "truncated"),
        (evil, "other than tensors"),
        (tmp_path / "missing.pt", "not found"),
    ]:
        with pytest.raises(InputError, match=message) as e:
            Predictor.load(path)
        assert e.value.path == str(path)
    assert not marker.exists()  # the pickled code never ran


def test_predict_cli(checkpoint, tmp_path):
    src = tmp_path / "in.npz"
    _motion().save(src)
    out = tmp_path / "out.npz"

    def run(*a):
        return subprocess.run(
            [sys.executable, "-m", "shapecast", "predict", *map(str, a)], capture_output=True, text=True, timeout=120
        )

    proc = run("--checkpoint", checkpoint, "--input", src, "--frames", 6, "-o", out)
    assert proc.returncode == 0, proc.stderr
    result = Motion.load(out)
    assert result.num_frames == 36 and result.predicted_from == 30
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 100)
    proc = run("--checkpoint", bad, "--input", src, "-o", tmp_path / "x.npz")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_checkpoints(name):
    path = bundled_checkpoint(name)
    ckpt = load_checkpoint(path)
    assert ckpt["model"]["name"] == name and ckpt["representation"] == "smpl72"
    assert path.with_suffix(".yaml").is_file()  # the resolved config beside it
    p = Predictor.load(path)
    out = p.predict(_motion(frames=p.past_frames + 5), 25)
    assert out.num_frames == p.past_frames + 30 and np.isfinite(out.poses).all()
