"""Models trained with action one-hots on motion without an action label: the no-action input (an
all-zero one-hot) and one warning, in the model, the Predictor, ``shapecast evaluate`` and
``shapecast predict``. The bundled martinez checkpoint takes no actions, so a tiny action model is
built here on the bundled checkpoint's statistics."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from shapecast import Motion, Predictor
from shapecast.data.store import StoreWriter
from shapecast.errors import InputError
from shapecast.forecast.checkpoint import load_checkpoint, save_checkpoint
from shapecast.forecast.predictor import bundled_checkpoint
from shapecast.models import build_model

ACTIONS = ["walking", "jumping"]


@pytest.fixture(scope="module")
def action_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = build_model("martinez", input_dim=72, past_frames=10, hidden_size=8, num_actions=len(ACTIONS))
    ckpt = load_checkpoint(bundled_checkpoint("martinez"))
    ckpt.update(
        model={"name": "martinez", "config": model.config.to_dict(), "state": model.state_dict()}, actions=ACTIONS
    )
    path = tmp_path_factory.mktemp("actions") / "martinez_actions.pt"
    save_checkpoint(path, ckpt)
    return path


def _motion(frames: int = 40, action: str = "") -> Motion:
    rng = np.random.default_rng(0)
    poses = 0.1 * rng.standard_normal((frames, 72)).cumsum(0) / np.sqrt(frames)
    return Motion(poses=poses, fps=25.0, action=action)


def test_index_minus_one_is_the_all_zero_one_hot():
    torch.manual_seed(0)
    model = build_model("martinez", input_dim=6, past_frames=5, hidden_size=8, num_actions=3).eval()
    past = torch.randn(2, 5, 6)
    with torch.no_grad():
        mixed = model(past, 3, torch.tensor([-1, 2]))
        none = model(past, 3, torch.zeros(2, 3))
        third = model(past, 3, torch.tensor([2, 2]))
    torch.testing.assert_close(mixed[0], none[0])
    torch.testing.assert_close(mixed[1], third[1])


def test_predictor_gives_unlabelled_input_the_no_action_input_with_a_warning(action_checkpoint):
    p = Predictor.load(action_checkpoint, device="cpu", range_check=False)
    past = _motion().poses.reshape(1, 40, 72)
    with pytest.warns(UserWarning, match="unlabelled motion: martinez was trained with action labels"):
        unlabelled = p.predict_features(past, 5, action="")
    with pytest.warns(UserWarning, match="no-action input"):
        assert np.array_equal(p.predict_features(past, 5), unlabelled)  # no action at all: the same
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a labelled input: no warning, and a different forecast
        labelled = p.predict_features(past, 5, action="jumping")
    assert not np.allclose(labelled, unlabelled)
    with pytest.raises(InputError, match="actions must be"):  # an unknown label is still an error
        p.predict_features(past, 5, action="flying")


def _unlabelled_store(path):
    rng = np.random.default_rng(1)
    with StoreWriter(path, kind="bvh", representation="smpl72", fps=25, compression=None) as w:
        for i in range(2):
            poses = 0.1 * rng.standard_normal((100, 72)).cumsum(0) / 10
            w.add(f"take_{i}", poses.astype(np.float32), trans=np.zeros((100, 3)), betas=np.zeros(10), split="train")
        w.finish()
    return path


def test_evaluate_scores_an_unlabelled_store_with_one_warning(action_checkpoint, tmp_path, run_cli):
    store = _unlabelled_store(tmp_path / "bvh.h5")
    out = tmp_path / "res"
    code, output = run_cli(
        [
            "evaluate",
            "-c",
            action_checkpoint,
            "--data",
            store,
            "--split",
            "train",
            "-p",
            "all",
            "--stride",
            "10",
            "-o",
            out,
            "--renders",
            "0",
        ]
    )
    assert code == 0, output
    assert output.count("warning: unlabelled motion: martinez") == 1  # once, not once per batch
    assert "unlabelled motion" in (out / "report.md").read_text()  # the report says so too


def test_predict_forecasts_an_unlabelled_motion_with_a_warning(action_checkpoint, tmp_path, run_cli):
    _motion().save(tmp_path / "m.npz")
    code, output = run_cli(
        ["predict", "-c", action_checkpoint, "-i", tmp_path / "m.npz", "-o", tmp_path / "p.npz", "-n", "5"]
    )
    assert code == 0, output
    assert output.count("warning: unlabelled motion: martinez") == 1
    assert Motion.load(tmp_path / "p.npz").num_frames == 45
