"""Stochastic forecasting: the sampler, its API and CLI, the renders, and the stochastic protocol
(DLow's metrics and windows) against hand-computed cases and a literal numpy port of DLow's
``motion_pred/eval.py``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from models_synthetic import write_synthetic_store
from scipy.spatial.distance import pdist, squareform
from test_data_joints import _rowvec_fk
from test_eval_h36m import _synthetic_sequence

from shapecast.body.skeletons import H36M_DLOW_JOINTS, h36m_skeleton
from shapecast.data.forecast_samples import SAMPLES_KEY, read_forecast_samples
from shapecast.data.motion import Motion
from shapecast.data.store import Store, StoreWriter
from shapecast.errors import InputError
from shapecast.evaluation.diversity import (
    Copies,
    diversity_windows,
    evaluate_diversity,
    multimodal_groups,
)
from shapecast.evaluation.evaluate import load_eval_data
from shapecast.evaluation.metrics import average_pairwise_distance_m, best_of_k_errors_m
from shapecast.evaluation.protocols import PROTOCOLS, DiversityProtocol
from shapecast.forecast.predictor import Predictor
from shapecast.training.config import TrainConfig
from shapecast.training.trainer import train

TINY_SAMPLER = dict(
    hidden=16,
    encoder_blocks=1,
    decoder_blocks=1,
    latent_dim=4,
    past_coefficients=4,
    dct_coefficients=4,
    train_samples=3,
)


# --- metrics ---------------------------------------------------------------------------------------


def test_apd_of_identical_samples_is_zero_and_of_three_is_the_mean_pair_distance():
    same = torch.ones(1, 5, 4, 6, dtype=torch.float64).mul(0.3)
    assert float(average_pairwise_distance_m(same)[0]) == pytest.approx(0.0, abs=1e-9)
    # Three futures of one frame, one joint: distances 3 (a-b), 4 (a-c), 5 (b-c) -> mean 4.
    three = torch.tensor([[[[0.0, 0, 0]], [[3.0, 0, 0]], [[0.0, 4, 0]]]], dtype=torch.float64)
    assert float(average_pairwise_distance_m(three)[0]) == pytest.approx(4.0)
    assert float(average_pairwise_distance_m(three[:, :1])[0]) == 0.0  # K = 1: no pair


def test_best_of_k_errors_hand_computed():
    truth = torch.zeros(1, 1, 2, 3, dtype=torch.float64)  # two frames of one flat 3-value pose
    samples = torch.tensor(
        [
            [
                [[1.0, 0, 0], [1.0, 0, 0]],  # per-frame distances 1, 1: ADE 1, FDE 1
                [[0.0, 0, 0], [0.0, 3, 4]],  # 0, 5: ADE 2.5, FDE 5
            ]
        ],
        dtype=torch.float64,
    )
    ade, fde = best_of_k_errors_m(samples, truth)
    assert float(ade[0, 0]) == pytest.approx(1.0) and float(fde[0, 0]) == pytest.approx(1.0)
    # A sampler that contains the ground truth scores 0.
    with_truth = torch.cat([samples, truth], dim=1)
    ade, fde = best_of_k_errors_m(with_truth, truth)
    assert float(ade[0, 0]) == 0.0 and float(fde[0, 0]) == 0.0


def _dlow_stats(pred: np.ndarray, gt: np.ndarray, gt_multi: np.ndarray) -> dict[str, float]:
    """DLow's compute_diversity / compute_ade / compute_fde / compute_mmade / compute_mmfde, as written."""

    def ade(p, g):
        return np.linalg.norm(p - g, axis=2).mean(axis=1).min()

    def fde(p, g):
        return np.linalg.norm(p - g, axis=2)[:, -1].min()

    return {
        "apd": pdist(pred.reshape(pred.shape[0], -1)).mean() if len(pred) > 1 else 0.0,
        "ade": ade(pred, gt),
        "fde": fde(pred, gt),
        "mmade": np.mean([ade(pred, g) for g in gt_multi]),
        "mmfde": np.mean([fde(pred, g) for g in gt_multi]),
    }


def test_metrics_equal_dlow_on_random_samples():
    rng = np.random.default_rng(0)
    pred, gt, multi = rng.normal(size=(7, 9, 12)), rng.normal(size=(9, 12)), rng.normal(size=(4, 9, 12))
    ref = _dlow_stats(pred, gt, multi)
    p = torch.as_tensor(pred)[None]
    ade, fde = best_of_k_errors_m(p, torch.as_tensor(gt)[None, None])
    mm_ade, mm_fde = best_of_k_errors_m(p, torch.as_tensor(multi)[None])
    got = {
        "apd": float(average_pairwise_distance_m(p)[0]),
        "ade": float(ade[0, 0]),
        "fde": float(fde[0, 0]),
        "mmade": float(mm_ade.mean()),
        "mmfde": float(mm_fde.mean()),
    }
    assert got == pytest.approx(ref, rel=1e-9)


def test_multimodal_groups_equal_a_literal_loop():
    rng = np.random.default_rng(1)
    last = rng.normal(0, 0.25, (40, 6))
    groups = multimodal_groups(torch.as_tensor(last), 0.5)
    pd = squareform(pdist(last))  # DLow's get_multimodal_gt
    for i in range(len(last)):
        expected = [j for j in range(len(last)) if pd[i, j] < 0.5]
        assert groups[i].tolist() == expected and i in expected
    assert 1 < np.mean([len(g) for g in groups]) < len(last)  # the threshold separates something here


def test_windows_follow_dlow_iter_generator():
    proto = PROTOCOLS["diverse_h36m"]
    lengths = {"a": 300, "b": 125, "c": 126, "d": 151}
    literal = [(name, i) for name, t in lengths.items() for i in range(0, t - (25 + 100), 25)]
    assert [(w.sequence, w.start) for w in diversity_windows(proto, lengths)] == literal
    assert ("b", 0) not in literal and ("c", 0) in literal and ("d", 25) in literal


# --- the protocol end to end ---------------------------------------------------------------------------


def _joints_store(path: Path, lengths=(160, 190, 140), fps: float = 50.0) -> Path:
    """A cmu_joints48 store of smooth random joint trajectories (mm), all in the test split."""
    rng = np.random.default_rng(2)
    with StoreWriter(path, kind="cmu", representation="cmu_joints48", fps=fps, compression=None) as w:
        for n, t in enumerate(lengths):
            base = rng.normal(0, 300, (1, 48))
            x = base + np.cumsum(rng.normal(0, 8, (t, 48)), axis=0)
            w.add(
                f"test.seq{n}",
                x.astype(np.float32),
                split="test",
                action="a",
                subject="",
                subaction=str(n),
                source="synthetic",
            )
        w.finish(stats_over="all")
    return path


class _Fixed:
    """A sampler stub: futures = last observed frame + fixed offsets (K, F, D), seed-independent."""

    def __init__(self, offsets: np.ndarray):
        self.offsets = torch.as_tensor(offsets, dtype=torch.float32)
        self.name, self.past_frames, self.fps, self.representation = "fixed", 1, None, None

    def sample_features(self, past, frames, k, seed=0):
        return past[:, -1:][:, None] + self.offsets[None, :k, :frames]


def test_evaluate_diversity_equals_dlow_compute_stats(tmp_path):
    store = _joints_store(tmp_path / "j.h5")
    data = load_eval_data(store)
    proto = DiversityProtocol(
        "tiny",
        "cmu_joints48",
        fps=50.0,
        observed_frames=5,
        predicted_frames=20,
        stride=7,
        samples=4,
        multimodal_threshold_m=1.2,
    )
    offsets = np.random.default_rng(3).normal(0, 30, (4, 20, 48))
    got = evaluate_diversity([_Fixed(offsets)], data, proto, batch_size=3)[0]
    # Literal: every window, positions in metres, DLow's per-window stats averaged.
    windows = [(n, i) for n, x in data.features.items() for i in range(0, len(x) - 25, 7)]
    traj = np.stack([data.features[n][i : i + 25] for n, i in windows]).astype(np.float64) / 1000
    pd = squareform(pdist(traj[:, 4]))
    stats = []
    for w, (n, i) in enumerate(windows):
        pred = (data.features[n][i + 4].astype(np.float64) + offsets.astype(np.float32).astype(np.float64)) / 1000
        stats.append(_dlow_stats(pred, traj[w, 5:], traj[np.nonzero(pd[w] < 1.2)][:, 5:]))
    assert got.windows == len(windows)
    spread = [
        pdist(traj[np.nonzero(pd[w] < 1.2)][:, 5:].reshape(-1, 20 * 48)).mean()
        for w in range(len(windows))
        if (pd[w] < 1.2).sum() > 1
    ]
    assert spread and got.ground_truth_apd == pytest.approx(np.mean(spread), rel=1e-9)
    for m in ("apd", "ade", "fde", "mmade", "mmfde"):
        assert got.metrics[m] == pytest.approx(np.mean([s[m] for s in stats]), rel=1e-5), m


def test_zero_velocity_copies_have_no_diversity(tmp_path):
    data = load_eval_data(_joints_store(tmp_path / "j.h5"))
    proto = DiversityProtocol("tiny", "cmu_joints48", observed_frames=5, predicted_frames=20, stride=9, samples=3)
    zv = Predictor.from_model("zero_velocity", representation="cmu_joints48", fps=50.0)
    r = evaluate_diversity([Copies(zv)], data, proto)[0]
    assert r.metrics["apd"] == pytest.approx(0.0, abs=1e-9) and r.metrics["ade"] > 0
    with pytest.raises(InputError, match="deterministic"):
        zv.sample_features(np.zeros((1, 5, 48), np.float32), 4, k=2)


def test_wrong_rate_is_refused(tmp_path):
    data = load_eval_data(_joints_store(tmp_path / "j.h5", fps=25.0))
    with pytest.raises(InputError, match="50 fps"):
        evaluate_diversity([], data, PROTOCOLS["diverse_cmu"])


# --- Human3.6M: pack at 50 Hz with the DLow split and score --------------------------------------------


def test_h36m_recipe_packs_at_50hz_with_the_dlow_split_and_scores(tmp_path, run_cli):
    rng = np.random.default_rng(0)
    raw = {}
    for subject in ("S1", "S5", "S9", "S11"):
        for sub in ("1", "2"):
            x = _synthetic_sequence(rng, 180 + 10 * int(sub))
            raw[(subject, sub)] = x
            path = tmp_path / "h36m" / subject / f"walking_{sub}.txt"
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savetxt(path, x, delimiter=",", fmt="%.8f")
    store = tmp_path / "dlow.h5"
    code, out = run_cli(
        [
            "pack",
            "h36m",
            tmp_path / "h36m",
            "-o",
            store,
            "--fps",
            "50",
            "--split",
            "dlow",
            "--representation",
            "h36m_joints48",
            "-q",
        ]
    )
    assert code == 0, out
    with Store(store) as s:
        assert (s.representation, s.skeleton_name, s.fps) == ("h36m_joints48", "h36m16", 50.0)
        assert sorted(s.splits["train"]) == ["S1.walking_1", "S1.walking_2", "S5.walking_1", "S5.walking_2"]
        assert sorted(s.splits["test"]) == ["S11.walking_1", "S11.walking_2", "S9.walking_1", "S9.walking_2"]
        got = s.features("S9.walking_2")
        x = raw[("S9", "2")]
        assert got.shape == (len(x), 48)  # 50 Hz: every frame of the file
        skel = h36m_skeleton()
        offsets_mm = skel.offsets_m * 1000
        for t in (0, 17, len(x) - 1):
            ref = _rowvec_fk(x[t], skel.parents, offsets_mm, keep_root_rotation=True)[list(H36M_DLOW_JOINTS)].reshape(
                -1
            )
            np.testing.assert_allclose(got[t], ref, atol=2e-3)
    code, out = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "-d",
            store,
            "--protocol",
            "diverse_h36m",
            "-o",
            tmp_path / "res",
            "--samples",
            "3",
        ]
    )
    assert code == 0, out
    rows = json.loads((tmp_path / "res" / "results.json").read_text())
    # 4 test files of 190 and 200 frames: windows start at 0, 25, 50 (< 65 and < 75), 3 each.
    assert rows[0]["model"] == "zero_velocity" and rows[0]["windows"] == 12 and rows[0]["samples"] == 3
    assert rows[0]["metrics"]["apd"] == pytest.approx(0.0, abs=1e-9) and rows[0]["metrics"]["ade"] > 0
    assert "APD" in (tmp_path / "res" / "report.md").read_text()


# --- the sampler: training, API, CLI, renders ----------------------------------------------------------


def _sampler_config(store: Path, out_dir: Path) -> TrainConfig:
    return TrainConfig.from_dict(
        {
            "model": {"name": "sampler", **TINY_SAMPLER, "dropout": 0.1},
            "data": {"store": str(store), "past_frames": 10, "future_frames": 8},
            "optim": {"iterations": 6, "batch_size": 8, "lr": 1e-3},
            "eval": {"every": 3, "windows": 8, "future_frames": 8},
            "run": {"out_dir": str(out_dir), "progress": False, "log_every": 2, "seed": 0},
        }
    )


@pytest.fixture(scope="module")
def sampler_run(tmp_path_factory):
    """A sampler trained a few steps through the trainer on the synthetic smpl72 store."""
    root = tmp_path_factory.mktemp("sampler")
    store = write_synthetic_store(root / "synthetic.h5")
    result = train(_sampler_config(store, root / "run"))
    return store, root / "run" / "last.pt", result


def test_a_resumed_sampler_run_equals_the_uninterrupted_one(sampler_run, tmp_path):
    """Its codes and dropout come from torch's generator, which checkpoints keep: resume is exact."""
    store, ckpt, _ = sampler_run
    cfg = _sampler_config(store, tmp_path / "split")
    train(cfg, max_steps=2)
    train(cfg, resume=True)
    full, split = torch.load(ckpt, weights_only=True), torch.load(tmp_path / "split" / "last.pt", weights_only=True)
    assert split["step"] == full["step"] == 6
    for name, value in full["model"]["state"].items():
        torch.testing.assert_close(split["model"]["state"][name], value, rtol=0, atol=0, msg=name)


def test_the_sampler_trains_through_the_trainer_and_logs_its_terms(sampler_run):
    _, ckpt, result = sampler_run
    assert result.step == 6 and ckpt.exists()
    header = (ckpt.parent / "train.csv").read_text().splitlines()[0]
    assert {"best_of_k", "diversity", "mean"} <= set(header.split(","))


def test_predictor_sample_shapes_seeds_and_the_deterministic_mode(sampler_run):
    store, ckpt, _ = sampler_run
    p = Predictor.load(ckpt, device="cpu", range_check=False)  # random synthetic poses: no prior blending
    with Store(store) as s:
        x = s.features(s.split("test")[0])[:12]
    drawn = p.sample_features(x, 8, k=5, seed=7)
    assert drawn.shape == (5, 8, 72) and isinstance(drawn, np.ndarray)
    assert p.sample_features(x[None].repeat(2, 0), 8, k=5, seed=7).shape == (2, 5, 8, 72)
    np.testing.assert_array_equal(drawn, p.sample_features(x, 8, k=5, seed=7))  # same seed, same futures
    assert not np.allclose(drawn, p.sample_features(x, 8, k=5, seed=8))  # another seed, others
    assert np.abs(drawn[0] - drawn[1]).max() > 1e-4  # the K differ
    # Longer than one pass (8 frames): every sample rolls out on its own.
    assert p.sample_features(x, 20, k=3, seed=0).shape == (3, 20, 72)
    motion = Motion(x.reshape(-1, 24, 3), fps=25.0, trans=np.zeros((len(x), 3), np.float32))
    motions = p.sample(motion, 8, k=4, seed=1)
    assert len(motions) == 4 and all(m.num_frames == 20 and m.predicted_from == 12 for m in motions)
    np.testing.assert_array_equal(motions[0].poses[:12], motion.poses)
    # predict gives the mode: the network's z = 0 forecast, whatever the seed.
    mode = p.predict(motion, 8)
    with torch.no_grad():
        norm = (torch.as_tensor(x) - p.mean) / p.std
        z0 = (p.model(norm[None], 8) * p.std + p.mean)[0].numpy()
    free = [
        c for c in range(72) if c not in p.hold_dims
    ]  # held columns (root orientation, constant ones) stay at the last frame
    np.testing.assert_allclose(mode.features[12:, free], z0[:, free], atol=1e-5)
    np.testing.assert_array_equal(mode.features[12:, p.hold_dims], np.repeat(x[-1:, p.hold_dims], 8, 0))


def test_predict_samples_cli_writes_a_sample_axis_and_render_samples_draws_them(sampler_run, tmp_path, run_cli):
    store, ckpt, _ = sampler_run
    with Store(store) as s:
        x = s.features(s.split("test")[0])[:12]
    src = tmp_path / "in.npz"
    Motion(x.reshape(-1, 24, 3), fps=25.0, trans=np.zeros((12, 3), np.float32)).save(src)
    out = tmp_path / "out.npz"
    code, text = run_cli(
        ["predict", "-i", src, "-o", out, "-c", ckpt, "-n", "6", "--samples", "4", "--seed", "3", "--no-range-check"]
    )
    assert code == 0, text
    assert "4 sampled" in " ".join(text.split())
    z = np.load(out)
    assert z[SAMPLES_KEY].shape == (4, 6, 72) and int(z["sample_seed"]) == 3
    forecast, motions = read_forecast_samples(out)
    assert forecast.predicted_from == 12 and len(motions) == 4
    np.testing.assert_allclose(motions[2].features[12:], z[SAMPLES_KEY][2], atol=1e-6)
    gif = tmp_path / "fan.gif"
    code, text = run_cli(["render", out, "--samples", "-o", gif, "--size", "64", "--fps", "12.5"])
    assert code == 0, text
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 9 and im.size == (64, 64)  # 18 frames at 25 fps shown at 12.5
    code, text = run_cli(["render", src, "--samples", "-o", tmp_path / "x.gif"])
    assert code == 2 and "sample_features" in text  # a file without samples: one line


def test_samples_without_a_checkpoint_take_the_bundled_sampler_and_a_deterministic_one_is_refused(tmp_path, run_cli):
    src = tmp_path / "in.npz"
    Motion(np.zeros((60, 24, 3), np.float32), fps=25.0, trans=np.zeros((60, 3), np.float32)).save(src)
    code, text = run_cli(["predict", "-i", src, "-o", tmp_path / "o.npz", "--samples", "3", "-n", "5"])
    assert code == 0 and "3 sampled" in " ".join(text.split()), text
    assert np.load(tmp_path / "o.npz")[SAMPLES_KEY].shape == (3, 5, 72)
    code, text = run_cli(["predict", "-i", src, "-o", tmp_path / "p.npz", "-c", "dct_mlp", "--samples", "3"])
    assert code == 2 and "deterministic" in text
