"""Protocol ``cmu256`` against its draw written out, ``all`` at another frame rate, and the two
Euler std filters against the published recipes on the synthetic Human3.6M files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_eval_h36m import (
    ACTIONS,
    _pack_with_store_writer,
    _reference_euler,
    _reference_zero_velocity,
    _write_h36m_tree,
)

from shapecast.data.representation import get_representation
from shapecast.data.store import StoreWriter
from shapecast.evaluation.evaluate import evaluate_predictors, load_eval_data
from shapecast.evaluation.protocols import PROTOCOLS, SequenceRef, get_protocol, horizon_frames
from shapecast.forecast.predictor import Predictor
from shapecast.models.base import ModelConfig, MotionModel

# --- cmu256 ------------------------------------------------------------------------------------


def test_cmu256_windows_equal_the_literal_draw():
    seqs = [
        SequenceRef("test.walking_10", "walking", 91, "", "10"),
        SequenceRef("test.walking_6", "walking", 104, "", "6"),
        SequenceRef("test.walking_1", "walking", 75, "", "1"),  # no 75-frame window to spare: left out
        SequenceRef("test.soccer_1", "soccer", 124, "", "1"),
    ]
    with pytest.warns(UserWarning, match="test.walking_1 left out"):
        wins = PROTOCOLS["cmu256"].windows(seqs)
    # Per action one fresh RandomState(1234567890); the draws cycle over the sequences in the
    # order of their numbers; i = randint(0, T - 75); observed i .. i+49, predicted i+50 .. i+74.
    rng = np.random.RandomState(1234567890)
    walking = []
    for n in range(256):
        name, t = (("test.walking_6", 104), ("test.walking_10", 91))[n % 2]
        walking.append((name, rng.randint(0, t - 75)))
    rng = np.random.RandomState(1234567890)
    soccer = [("test.soccer_1", rng.randint(0, 124 - 75)) for _ in range(256)]
    assert [(w.sequence, w.start) for w in wins["walking"]] == walking
    assert [(w.sequence, w.start) for w in wins["soccer"]] == soccer
    lengths = {s.name: s.num_frames for s in seqs}
    assert all(0 <= w.start and w.start + 75 < lengths[w.sequence] for ws in wins.values() for w in ws)
    p = PROTOCOLS["cmu256"]
    assert (p.observed_frames, p.predicted_frames, p.fps, p.horizons_ms[-1]) == (50, 25, 25.0, 1000)


def test_cmu256_skips_an_action_without_windows():
    with pytest.warns(UserWarning, match="skipping 'running'"):
        wins = PROTOCOLS["cmu256"].windows([SequenceRef("test.running_1", "running", 34, "", "1")])
    assert wins == {}


# --- all at any fps -----------------------------------------------------------------------------


def _cmu_store(path, fps: float, frames: int = 200):
    rng = np.random.default_rng(1)
    with StoreWriter(path, kind="cmu", representation="cmu117", fps=fps, compression=None) as w:
        for split in ("train", "test"):
            for action in ("jumping", "running"):
                t = np.arange(frames)[:, None] / fps
                x = 0.3 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0, (1, 117)) * t + rng.uniform(0, 6, (1, 117)))
                w.add(f"{split}.{action}_1", x.astype(np.float32), split=split, action=action, subaction="1")
        w.finish()
    return path


def test_all_protocol_at_30_fps(tmp_path, run_cli):
    store = _cmu_store(tmp_path / "cmu30.h5", 30.0)
    out = tmp_path / "res"
    code, output = run_cli(
        ["evaluate", "-m", "zero_velocity", "--data", store, "--protocol", "all:10", "-o", out, "--renders", "0"]
    )
    assert code == 0, output
    cfg = json.loads((out / "config.json").read_text())
    # 2 s observed + 1 s predicted at 30 fps: 60 + 30 frames; starts 0, 10, ..., 110 of 200 frames
    assert (cfg["protocol"]["observed_frames"], cfg["protocol"]["predicted_frames"]) == (60, 30)
    assert cfg["windows_per_action"] == {"jumping": 12, "running": 12}
    rows = [
        r
        for r in json.loads((out / "results.json").read_text())
        if r["model"] == "zero_velocity" and r["metric"] == "mpjpe_mm"
    ]
    assert sorted({r["horizon_ms"] for r in rows}) == [80, 160, 320, 400, 560, 1000]
    assert (
        "nearest predicted frame" in (out / "report.md").read_text()
        and "80 ms -> frame 2 (66.7 ms)" in (out / "report.md").read_text()
    )
    # The value at a horizon is the error of its nearest frame, computed here directly.
    rep = get_representation("cmu117")
    x = torch.as_tensor(load_eval_data(store).features["test.jumping_1"], dtype=torch.float64)
    joints = rep.joints_m(rep.zero_root(x, translation=True))
    for h in (80, 1000):
        k = horizon_frames(h, 30.0, nearest=True)  # 80 ms -> 2, 1000 ms -> 30
        ref = np.mean(
            [(joints[s + 59 + k] - joints[s + 59]).norm(dim=-1).mean().item() * 1000 for s in range(0, 111, 10)]
        )
        got = next(r["value"] for r in rows if r["action"] == "jumping" and r["horizon_ms"] == h)
        assert got == pytest.approx(ref, rel=1e-4)
    assert get_protocol("all").at_fps(25.0) == get_protocol("all")
    with pytest.raises(ValueError):
        horizon_frames(80, 30.0)  # the fixed-rate protocols stay exact


def test_fixed_rate_protocols_still_refuse_another_rate(tmp_path, run_cli):
    store = _cmu_store(tmp_path / "cmu30.h5", 30.0)
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "--data",
            store,
            "--protocol",
            "cmu256",
            "-o",
            tmp_path / "o",
            "--renders",
            "0",
        ]
    )
    assert code == 2 and "defined at 25 fps" in output


# --- Euler std filter -----------------------------------------------------------------------------

_STEP = np.full(99, 0.02)
_STEP[9:12] = 0.0  # joint 2 held still by the predictor: the prediction-side filter drops it


class _DriftModel(MotionModel):
    """The last observed frame plus a steady drift (a model whose prediction is constant in some
    columns where the ground truth moves). Not registered: it lives in this test only."""

    name = "drift"
    trainable = False

    def predict_native(self, past: torch.Tensor, frames: int, action: torch.Tensor | None) -> torch.Tensor:
        k = torch.arange(1, frames + 1, dtype=past.dtype)[None, :, None]
        return past[:, -1:] + k * torch.as_tensor(_STEP, dtype=past.dtype)


def _drift() -> Predictor:
    """``_DriftModel`` as a Predictor on raw h36m99 features (identity normalisation: the drift is
    in raw units)."""
    model = _DriftModel(ModelConfig(input_dim=99, past_frames=1))
    return Predictor(model, torch.zeros(99), torch.ones(99), "h36m99", 25.0, device="cpu")


def _reference_drift(data, std_filter: str) -> dict[str, list[float]]:
    """The Euler recipe written out for ``_DriftModel``, with either std filter."""
    return _reference_euler(data, lambda sel: sel[49] + np.arange(1, 26)[:, None] * _STEP, std_filter)


def test_both_std_filters_equal_their_recipes(tmp_path):
    data = _write_h36m_tree(tmp_path / "h36m")
    ev = load_eval_data(_pack_with_store_writer(data, tmp_path / "h36m.h5"))
    results = {
        f: evaluate_predictors([_drift()], ev, PROTOCOLS["martinez8"], std_filter=f)[0] for f in ("truth", "prediction")
    }
    for std_filter, result in results.items():
        ref = _reference_drift(data, std_filter)
        for action in ACTIONS:
            got = [result.value(action, "euler", h) for h in (80, 160, 320, 400, 560, 1000)]
            np.testing.assert_allclose(got, ref[action], rtol=1e-5, atol=1e-6)
    # The filters differ here (joint 2 moves in the truth, not in the prediction); MPJPE does not care.
    assert results["prediction"].value("walking", "euler", 1000) < results["truth"].value("walking", "euler", 1000)
    np.testing.assert_array_equal(
        results["prediction"].curves["walking"]["mpjpe_mm"], results["truth"].curves["walking"]["mpjpe_mm"]
    )


def test_std_filter_option_of_evaluate(tmp_path, run_cli):
    data = _write_h36m_tree(tmp_path / "h36m")
    store = _pack_with_store_writer(data, tmp_path / "h36m.h5")
    rows = {}
    for std_filter in ("truth", "prediction"):
        out = tmp_path / std_filter
        code, output = run_cli(
            [
                "evaluate",
                "-m",
                "zero_velocity",
                "--data",
                store,
                "--protocol",
                "martinez8",
                "--std-filter",
                std_filter,
                "-o",
                out,
                "--renders",
                "0",
            ]
        )
        assert code == 0, output
        rows[std_filter] = json.loads((out / "results.json").read_text())
        assert json.loads((out / "config.json").read_text())["std_filter"] == std_filter
    ref = _reference_zero_velocity(data)
    for action in ACTIONS:
        got = [
            next(
                r["value"]
                for r in rows["truth"]
                if r["action"] == action and r["metric"] == "euler" and r["horizon_ms"] == h
            )
            for h in (80, 160, 320, 400, 560, 1000)
        ]
        np.testing.assert_allclose(got, ref[action], rtol=1e-5, atol=1e-6)
    # Read on the prediction, zero-velocity keeps no column: an Euler error of 0 (why the published
    # zero-velocity rows must come from the ground-truth filter).
    assert all(r["value"] == 0 for r in rows["prediction"] if r["metric"] == "euler")
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "--data",
            store,
            "--std-filter",
            "model",
            "-o",
            tmp_path / "x",
            "--renders",
            "0",
        ]
    )
    assert code == 2 and "--std-filter must be one of truth, prediction" in output


def test_euler_error_std_filter_option():
    from shapecast.evaluation.metrics import euler_error

    gt = torch.zeros(1, 5, 9, dtype=torch.float64)
    gt[0, :, 6] = torch.linspace(0.1, 0.5, 5)  # a moving joint
    pred = torch.zeros_like(gt)
    pred[0, :, 6] = 0.3  # predicted still
    truth = euler_error(pred, gt, 3, [0, 1, 2, 3, 4, 5])
    assert torch.allclose(truth, (gt[0, :, 6] - 0.3).abs()[None])
    assert torch.equal(
        euler_error(pred, gt, 3, [0, 1, 2, 3, 4, 5], std_filter="prediction"), torch.zeros(1, 5, dtype=torch.float64)
    )
    with pytest.raises(ValueError, match="std_filter"):
        euler_error(pred, gt, 3, [], std_filter="both")
