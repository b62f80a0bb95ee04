"""The recipes of docs/architecture.md ("A new metric / protocol / pack kind / reader / model in N
steps"): each test adds a throw-away one by exactly those steps, uses it through the public path
(the CLI, ``read_any``, ``Predictor``) and leaves the registries as they were."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from models_synthetic import write_synthetic_store
from test_diverse import _joints_store

import shapecast
import shapecast.retarget  # noqa: F401  (registers the bvh pack kind before the registries are saved)
from shapecast.data import formats, packing
from shapecast.data.motion import Motion
from shapecast.data.store import Store
from shapecast.evaluation import evaluate, protocols
from shapecast.models import registry


@pytest.fixture(autouse=True)
def registries():
    """Every registry back as it was after the test: what the test registered is gone."""
    packing.pack_kinds(), registry.available_models()  # every built-in one registered before the copies
    saved = [
        (r, r.copy())
        for r in (evaluate._METRICS, protocols.PROTOCOLS, packing._KINDS, formats._READERS, registry._MODELS)
    ]
    yield
    for live, before in saved:
        live.clear()
        if isinstance(live, dict):
            live.update(before)
        else:
            live.extend(before)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_synthetic_store(tmp_path_factory.mktemp("store") / "synthetic.h5")


# A made-up motion format for the reader and the pack kind: a header line, then per frame the 72
# axis-angle values and the 3 translation values.
TOY_HEADER = "TOYMOTION fps="


def write_toy(path: Path, frames: int = 12, fps: float = 30.0, seed: int = 0) -> np.ndarray:
    values = np.random.default_rng(seed).normal(0, 0.2, (frames, 75)).astype(np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(TOY_HEADER + f"{fps:g}\n" + "\n".join(" ".join(f"{v:.6f}" for v in row) for row in values) + "\n")
    return values


def read_toy(path: Path) -> Motion:
    """A toy file -> Motion: poses (T, 24, 3), trans (T, 3)."""
    lines = Path(path).read_text().splitlines()
    values = np.loadtxt(lines[1:], dtype=np.float32, ndmin=2)
    return Motion(
        values[:, :72].reshape(-1, 24, 3),
        trans=values[:, 72:],
        fps=float(lines[0][len(TOY_HEADER) :]),
        source=str(path),
    )


def test_a_new_metric_appears_in_the_report(store, tmp_path, run_cli):
    from shapecast.evaluation import Metric, register_metric

    # Step 1: the pure tensor function (B, T, D) x 2 -> (B, T).
    def max_abs_error(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
        return (pred - gt).abs().amax(-1)

    # Step 2: its registration.
    register_metric(
        Metric(
            "max_abs",
            lambda c: max_abs_error(c.future, c.truth.future),
            "largest feature error of the predicted frame",
            decimals=3,
        )
    )
    code, out = run_cli(
        [
            "evaluate",
            "--data",
            store,
            "-m",
            "zero_velocity",
            "--protocol",
            "all",
            "--renders",
            "0",
            "--no-baselines",
            "-o",
            tmp_path,
        ]
    )
    assert code == 0, out
    report = (tmp_path / "report.md").read_text()
    assert "## max_abs: largest feature error of the predicted frame" in report
    row = next(line for line in report.split("## max_abs")[1].splitlines() if line.startswith("| **average** |"))
    assert all(len(cell.strip().split(".")[1]) == 3 for cell in row.split("|")[3:-1])  # its decimals
    values = [r["value"] for r in json.loads((tmp_path / "results.json").read_text()) if r["metric"] == "max_abs"]
    assert values and all(v > 0 for v in values)


def test_a_new_protocol_is_found_by_name_and_scored(store, tmp_path, run_cli):
    from shapecast.evaluation.protocols import Protocol, get_protocol, register_protocol

    # Step 1: its registration (a window rule of Protocol: strided, here every 10th frame).
    register_protocol(
        Protocol("every10", "strided", 25, 10, horizons_ms=(80, 400), stride=10, description="a test protocol")
    )
    assert get_protocol("every10", stochastic=False).stride == 10
    code, out = run_cli(
        ["evaluate", "--data", store, "-m", "zero_velocity", "--protocol", "every10", "--renders", "0", "-o", tmp_path]
    )
    assert code == 0, out
    assert "Protocol `every10`" in (tmp_path / "report.md").read_text()
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["windows_per_action"] == {"jumping": 13, "walking": 13}  # range(0, 160 - 35 + 1, 10)
    assert {r["horizon_ms"] for r in json.loads((tmp_path / "results.json").read_text())} == {80, 400}


def test_a_new_stochastic_protocol_is_found_by_name_and_scored(tmp_path, run_cli):
    from shapecast.evaluation.protocols import DiversityProtocol, get_protocol, register_protocol

    register_protocol(
        DiversityProtocol("tiny_diverse", "cmu_joints48", observed_frames=5, predicted_frames=20, stride=9, samples=3)
    )
    assert get_protocol("tiny_diverse", stochastic=True).samples == 3
    code, out = run_cli(
        [
            "evaluate",
            "--data",
            _joints_store(tmp_path / "j.h5"),
            "-m",
            "zero_velocity",
            "--protocol",
            "tiny_diverse",
            "-o",
            tmp_path / "out",
        ]
    )
    assert code == 0, out
    (result,) = json.loads((tmp_path / "out" / "results.json").read_text())
    assert result["protocol"] == "tiny_diverse" and result["samples"] == 3 and result["metrics"]["apd"] == 0.0


def test_a_new_pack_kind_packs_a_made_up_source(tmp_path, run_cli):
    from shapecast.data.packing import PackItem, PackKind, register_pack_kind, relative_name

    for i in range(3):
        write_toy(tmp_path / "src" / f"take_{i}.toy", seed=i)

    # Step 1 (a module of data/packs/): how to list the sources and read one into PackItems.
    def read(path: Path, source: Path, warn):
        yield PackItem(relative_name(path, source), read_toy(path))

    # Step 2: its registration (step 3, the import in data/packs/__init__.py, is this test's own import).
    register_pack_kind(
        PackKind(
            "toy",
            "smpl72",
            "made-up text motion",
            lambda source, warn: sorted(source.glob("*.toy")),
            read,
            {"default": lambda item: "test" if item.name.endswith("2") else "train"},
        )
    )
    code, out = run_cli(["pack", "toy", tmp_path / "src", "-o", tmp_path / "toy.h5", "-q"])
    assert code == 0, out
    with Store(tmp_path / "toy.h5") as s:
        assert s.kind == "toy" and s.fps == 30 and s.splits == {"train": ["take_0", "take_1"], "test": ["take_2"]}
        np.testing.assert_allclose(s.features("take_1"), read_toy(tmp_path / "src" / "take_1.toy").features, atol=1e-6)


def test_a_new_reader_reads_a_made_up_file(tmp_path):
    from shapecast.data.formats import Reader, read_any, register_reader

    values = write_toy(tmp_path / "clip.toy", frames=7, fps=60.0)
    # Step 1 is the reading function (read_toy above); step 2 its registration, found by content.
    register_reader(Reader("toy", lambda path, head: head.startswith(TOY_HEADER.encode()), read=read_toy))
    assert formats.detect_format(tmp_path / "clip.toy") == "toy"
    motion = read_any(tmp_path / "clip.toy")
    assert isinstance(motion, Motion) and motion.fps == 60.0 and motion.num_frames == 7
    np.testing.assert_allclose(motion.poses.reshape(7, 72), values[:, :72], atol=1e-6)


def test_a_new_model_trains_a_step_and_predicts_through_the_registry(store, tmp_path):
    from dataclasses import dataclass

    from torch import nn

    from shapecast.models import ModelConfig, MotionModel, register_model
    from shapecast.training.config import TrainConfig
    from shapecast.training.trainer import train

    # Step 1: its config dataclass (plain types) and the model, registered by name.
    @dataclass
    class LastFramePlusConfig(ModelConfig):
        past_frames: int = 4

    @register_model("last_frame_plus")
    class LastFramePlus(MotionModel):
        config_class = LastFramePlusConfig

        def __init__(self, config: LastFramePlusConfig):
            super().__init__(config)
            self.step = nn.Linear(config.input_dim, config.input_dim)

        def predict_native(self, past: torch.Tensor, frames: int, action=None) -> torch.Tensor:
            """past: (B, T, D) -> (B, frames, D): the last frame plus a learned offset per frame."""
            last = past[:, -1:]
            return last + self.step(last) * torch.arange(1, frames + 1, dtype=past.dtype, device=past.device)[:, None]

    config = TrainConfig.from_dict(
        {
            "model": {"name": "last_frame_plus"},
            "data": {"store": str(store), "past_frames": 4, "future_frames": 5},
            "optim": {"iterations": 1, "batch_size": 4, "lr": 1e-3},
            "eval": {"every": 1, "windows": 4, "future_frames": 5},
            "run": {"out_dir": str(tmp_path), "progress": False, "seed": 0},
        }
    )
    result = train(config)
    assert result.step == 1
    predictor = shapecast.Predictor.load(tmp_path / "best.pt", device="cpu")
    assert predictor.model_name == "last_frame_plus"
    future = predictor.predict_features(np.zeros((2, 4, 72), np.float32), frames=3)
    assert tuple(np.shape(future)) == (2, 3, 72)
