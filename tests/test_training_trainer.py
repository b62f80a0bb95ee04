"""The trainer: exact resume, logs, schedules, config handling, 2-process DDP on gloo."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from models_synthetic import write_synthetic_store

from shapecast.errors import InputError
from shapecast.training import trainer
from shapecast.training.config import ScheduleConfig, TrainConfig, budget_run_overrides, load_config
from shapecast.training.optim import lr_factor
from shapecast.training.trainer import train

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_synthetic_store(tmp_path_factory.mktemp("store") / "synthetic.h5")


def config(store: Path, out_dir: Path, **sections) -> TrainConfig:
    values = {
        "model": {"name": "dct_mlp", "num_blocks": 2, "output_frames": 5},
        "data": {"store": str(store), "past_frames": 10, "future_frames": 5},
        "optim": {"iterations": 8, "batch_size": 8, "lr": 1e-3, "clip_grad_norm": 1.0},
        "schedule": {"kind": "constant_then_linear", "constant_steps": 3},
        "eval": {"every": 4, "windows": 16, "future_frames": 10},
        "run": {"out_dir": str(out_dir), "progress": False, "log_every": 2, "seed": 3},
    }
    for k, v in sections.items():
        values[k] = v if k == "model" else {**values.get(k, {}), **v}
    return TrainConfig.from_dict(values)


def _state(path: Path) -> dict:
    return torch.load(path, weights_only=True)


@pytest.mark.parametrize(
    "model",
    [
        {"name": "dct_mlp", "num_blocks": 2, "output_frames": 5},
        # Two layers with dropout: the resumed run must also restore the torch RNG.
        {"name": "martinez", "hidden_size": 16, "num_layers": 2, "dropout": 0.3},
    ],
)
def test_resume_equals_uninterrupted_run(store, tmp_path, model):
    # Every augmentation on: their draws come from the per-step generator, so resuming is exact.
    data = {"time_reversal": True, "mirror": 0.5, "speed": [0.8, 1.25], "canonical_yaw": True, "std_floor": 0.1}
    full = train(config(store, tmp_path / "full", model=model, data=data))
    cfg = config(store, tmp_path / "split", model=model, data=data)
    part = train(cfg, max_steps=3)  # interrupted after step 3 (not a checkpoint step)
    assert part.step == 3 and _state(tmp_path / "split" / "last.pt")["step"] == 3
    resumed = train(cfg, resume=True)
    assert resumed.step == full.step == 8
    a, b = _state(tmp_path / "full" / "last.pt"), _state(tmp_path / "split" / "last.pt")
    for k, v in a["model"]["state"].items():
        assert torch.equal(v, b["model"]["state"][k]), k
    for (_ka, va), (_kb, vb) in zip(a["optimizer"]["state"].items(), b["optimizer"]["state"].items()):
        for name in va:
            assert torch.equal(torch.as_tensor(va[name]), torch.as_tensor(vb[name]))
    assert a["scheduler"] == b["scheduler"]
    # The logs of the resumed run equal the uninterrupted ones (apart from the timing column).

    def strip(p):
        return [
            ",".join(c for i, c in enumerate(line.split(",")) if i != idx)
            for line in p.read_text().splitlines()
            for idx in [p.read_text().splitlines()[0].split(",").index("it_per_s")]
        ]

    assert strip(tmp_path / "full" / "train.csv") == strip(tmp_path / "split" / "train.csv")
    assert (tmp_path / "full" / "val.csv").read_text() == (tmp_path / "split" / "val.csv").read_text()


def test_outputs_config_and_best_checkpoint(store, tmp_path):
    result = train(config(store, tmp_path))
    saved = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert saved["model"]["input_dim"] == 72 and saved["model"]["past_frames"] == 10
    assert saved["optim"]["iterations"] == 8
    best = _state(tmp_path / "best.pt")
    assert best["train_config"] == saved
    assert best["val"]["euler_mean"] == pytest.approx(result.best_metric)
    assert set(result.zero_velocity) >= {"euler_80ms", "euler_160ms", "euler_320ms", "euler_400ms"}
    # Root orientation (thesis) and the constant last joint are left out of the loss.
    assert best["loss_dims_ignored"] == [0, 1, 2, 69, 70, 71]
    assert (tmp_path / "tensorboard").is_dir() and (tmp_path / "curves.png").stat().st_size > 10_000
    rows = (tmp_path / "val.csv").read_text().splitlines()
    assert rows[0].startswith("step,loss,euler_80ms") and len(rows) == 3  # steps 4 and 8


def test_resume_refuses_a_different_config(store, tmp_path):
    train(config(store, tmp_path), max_steps=2)
    with pytest.raises(InputError, match="optim.lr"):
        train(config(store, tmp_path, optim={"lr": 5e-3}), resume=True)
    with pytest.raises(InputError, match="checkpoint not found"):
        train(config(store, tmp_path / "empty"), resume=True)


def test_a_run_from_before_a_model_setting_existed_resumes(store, tmp_path):
    """A checkpoint whose resolved model section lacks settings added since (physics_floor,
    floor_frames, representation) resumes: they were at their defaults in it."""
    from shapecast.forecast.checkpoint import load_checkpoint, save_checkpoint

    train(config(store, tmp_path), max_steps=2)
    ckpt = load_checkpoint(tmp_path / "last.pt")
    for key in ("physics_floor", "floor_frames", "representation"):
        del ckpt["train_config"]["model"][key]
    save_checkpoint(
        tmp_path / "last.pt", {k: v for k, v in ckpt.items() if k not in ("format", "version", "package_version")}
    )
    assert train(config(store, tmp_path), resume=True).step == config(store, tmp_path).optim.iterations
    with pytest.raises(InputError, match="model.physics_floor"):
        train(
            config(
                store, tmp_path, model={"name": "dct_mlp", "num_blocks": 2, "output_frames": 5, "physics_floor": True}
            ),
            resume=True,
        )


def test_baselines_are_not_trained(store, tmp_path):
    with pytest.raises(InputError, match="no trainable parameters"):
        train(config(store, tmp_path, model={"name": "zero_velocity"}))


def test_schedules():
    thesis = lr_factor(ScheduleConfig(kind="constant_then_linear", constant_steps=100), iterations=2000)
    assert [thesis(s) for s in (0, 99, 100, 1050, 2000)] == [1.0, 1.0, 1.0, pytest.approx(0.5), 0.0]
    martinez = lr_factor(ScheduleConfig(kind="step", step_every=10000, gamma=0.95), iterations=100000)
    assert martinez(9999) == 1.0 and martinez(10000) == 0.95 and martinez(25000) == pytest.approx(0.95**2)
    simlpe = lr_factor(ScheduleConfig(kind="piecewise", milestones=[30000], factors=[1e-5 / 3e-4]), iterations=40000)
    assert simlpe(29999) == 1.0 and 3e-4 * simlpe(30000) == pytest.approx(1e-5)


def test_validation_reads_each_horizon_at_its_frame():
    from shapecast.data.representation import get_representation
    from shapecast.evaluation.metrics import euler_error
    from shapecast.evaluation.validation import validation_scores

    rep = get_representation("smpl72")
    gt = torch.zeros(2, 25, rep.dim)
    pred = gt.clone()
    pred[:, :, 3] = torch.arange(1, 26) * 0.01  # the error grows with the frame
    actions, mean, std = torch.tensor([0, 1]), torch.zeros(rep.dim), torch.ones(rep.dim)
    per_frame = euler_error(pred, gt, rep.rotation_start, list(rep.root_orientation_dims)).mean(0)  # (25,)
    at = validation_scores(pred, gt, actions, rep, mean, std, 25.0, [80, 160, 320, 400, 560, 1000])
    assert [at[f"euler_{ms}ms"] for ms in (80, 160, 320, 400, 560, 1000)] == pytest.approx(
        [float(per_frame[k]) for k in (1, 3, 7, 9, 13, 24)]
    )
    short = validation_scores(pred[:, :10], gt[:, :10], actions, rep, mean, std, 25.0, [80, 1000])
    assert set(short) == {"euler_80ms", "euler_mean"} and short["euler_mean"] == short["euler_80ms"]


def test_config_file_overrides_and_errors(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("model: {name: martinez}\noptim: {lr: 1e-3}\n")
    cfg = load_config(path, ["optim.lr=5e-4", "model.hidden_size=64", "eval.horizons_ms=[80, 400]"])
    assert cfg.optim.lr == 5e-4 and cfg.model["hidden_size"] == 64 and cfg.eval.horizons_ms == [80, 400]
    path.write_text("model: {name: martinez}\noptim: {learning_rate: 1}\n")
    with pytest.raises(InputError, match="learning_rate"):
        load_config(path)
    with pytest.raises(InputError, match="section.key=value"):
        load_config(tmp_path / "c.yaml", ["lr"])


def test_budget_run_overrides_give_a_timed_run_without_validation():
    """What bench_accuracy and bench_diverse train with, on a recipe that validates and runs 10 minutes."""
    recipe = load_config(REPO / "configs/cmu/sampler.yaml")
    assert (recipe.data.val_split, recipe.optim.minutes, recipe.run.progress) == ("test", 10, True)
    cfg = load_config(REPO / "configs/cmu/sampler.yaml", budget_run_overrides("s.h5", "out/x", 2.5, 7, 1))
    assert (cfg.data.store, cfg.run.out_dir, cfg.optim.minutes) == ("s.h5", "out/x", 2.5)
    assert (cfg.data.val_split, cfg.run.seed, cfg.run.num_threads, cfg.run.progress) == ("none", 7, 1, False)
    steps = load_config(REPO / "configs/cmu/sampler.yaml", budget_run_overrides("s.h5", "out/x", None, 7, None))
    assert (steps.optim.minutes, steps.run.num_threads) == (recipe.optim.minutes, recipe.run.num_threads)
    assert (steps.data.val_split, steps.run.progress) == ("none", False)


def test_shipped_configs_are_valid():
    from shapecast.data.representation import get_representation
    from shapecast.models import build_model
    from shapecast.training.trainer import _resolve_model

    paths = sorted((REPO / "configs").rglob("*.yaml"))
    assert len(paths) >= 13
    for path in paths:
        cfg = load_config(path)
        rep = get_representation({"h36m": "h36m99", "cmu": "cmu117"}.get(path.parent.name, "smpl72"))
        resolved = _resolve_model(cfg, rep.dim, 15 if cfg.data.use_actions else 0, rep.name)
        model = build_model(resolved.pop("name"), resolved)  # every model setting is known and valid
        assert model.config.past_frames == cfg.data.past_frames and cfg.optim.iterations > 0, path
    thesis = load_config(REPO / "configs/thesis/srivastava.yaml")
    assert (thesis.optim.lr, thesis.optim.weight_decay, thesis.model["num_layers"], thesis.model["hidden_size"]) == (
        1e-3,
        5e-5,
        3,
        512,
    )
    assert (thesis.data.past_frames + thesis.data.future_frames, thesis.data.subsample) == (99, "window-2")
    ma = load_config(REPO / "configs/h36m/martinez_ma.yaml")
    assert (ma.optim.optimizer, ma.optim.lr, ma.optim.clip_grad_norm, ma.optim.batch_size, ma.optim.iterations) == (
        "sgd",
        0.005,
        5.0,
        16,
        100000,
    )
    assert (
        ma.schedule.kind,
        ma.schedule.step_every,
        ma.schedule.gamma,
        ma.model["hidden_size"],
        ma.data.use_actions,
    ) == ("step", 10000, 0.95, 1024, True)


def test_ddp_two_processes_on_gloo(store, tmp_path):
    """torchrun with 2 CPU processes: DDP averages the two ranks' gradients, so the result equals
    one process stepping on both ranks' batches together (SGD makes that comparison exact up to
    float rounding); only rank 0 writes."""
    cfg = config(
        store,
        tmp_path / "ddp",
        optim={"optimizer": "sgd", "lr": 0.05, "iterations": 4, "clip_grad_norm": None},
        schedule={"kind": "constant"},
        eval={"every": 4},
    )
    cfg_path = tmp_path / "ddp.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg.to_dict()))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO / "src")}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--standalone",
            "--nproc_per_node",
            "2",
            "-m",
            "shapecast",
            "train",
            "--config",
            str(cfg_path),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "ddp"
    assert sorted(p.name for p in out.glob("*.pt")) == ["best.pt", "last.pt"]
    ddp_state = _state(out / "last.pt")["model"]["state"]

    # Reference: a single process, each step on the concatenation of rank 0's and rank 1's windows.
    from shapecast.data.store import Store
    from shapecast.data.windows import WindowBatchSampler, WindowDataset
    from shapecast.models import build_model
    from shapecast.training.objective import loss_dim_weights
    from shapecast.training.trainer import _resolve_model

    with Store(store) as s:
        dataset = WindowDataset(s, "train", 10, 5, seed=cfg.run.seed)
        weights = loss_dim_weights(s.rep, torch.as_tensor(s.constant_dims), cfg.loss)
    resolved = _resolve_model(cfg, 72, 0)
    torch.manual_seed(cfg.run.seed)
    model = build_model("dct_mlp", {k: v for k, v in resolved.items() if k != "name"})
    opt = torch.optim.SGD(model.parameters(), lr=0.05)
    for step in range(4):
        batches = [WindowBatchSampler(dataset, 4, cfg.run.seed, r).batch(step) for r in (0, 1)]
        w = torch.cat([torch.cat([b["past"], b["future"]], 1) for b in batches])
        loss, _ = model.loss(w[:, :10], w[:, 10:], None, weights)
        opt.zero_grad()
        loss.backward()
        opt.step()
    for k, v in model.state_dict().items():
        torch.testing.assert_close(ddp_state[k], v, atol=1e-6, rtol=1e-5)
    assert not torch.equal(
        ddp_state["fc_out.weight"],
        build_model("dct_mlp", {k: v for k, v in resolved.items() if k != "name"}).fc_out.weight,
    )


def test_ctrl_c_saves_last_checkpoint_and_resume_continues(store, tmp_path):
    """SIGINT during `shapecast train` stops at a step boundary, writes last.pt, exits cleanly."""
    import signal
    import time

    cfg = config(store, tmp_path / "run", optim={"iterations": 1_000_000}, eval={"every": 1_000_000})
    cfg_path = tmp_path / "c.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg.to_dict()))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "shapecast", "train", "--config", str(cfg_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.time() + 120
    while not (tmp_path / "run" / "config.yaml").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(1.5)  # some training steps
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    assert "interrupted" in out
    step = _state(tmp_path / "run" / "last.pt")["step"]
    assert 0 < step < 1_000_000
    resumed = train(
        config(store, tmp_path / "run", optim={"iterations": step + 2}, eval={"every": 1_000_000}), resume=True
    )
    assert resumed.step == step + 2


def test_time_budget_stops_on_time_and_the_schedule_reaches_its_end(store, tmp_path):
    """optim.minutes: the loop stops within 2% of the budget (a step of this tiny model takes ~5 ms
    of the 12 s; 2% leaves room for a step slowed 50x by the other test worker, as seen in CI) and
    the linear decay, laid over the budget, ends near 0 (within the last 5% of the schedule)."""
    cfg = config(
        store,
        tmp_path,
        optim={"minutes": 0.2, "iterations": 20},
        schedule={"kind": "constant_then_linear", "constant_steps": 10},
        data={"val_split": "none"},
        eval={"every": 10**9},
    )
    result = train(cfg)
    ckpt = _state(tmp_path / "last.pt")
    assert ckpt["elapsed_s"] == pytest.approx(12.0, rel=0.02)
    assert result.step == ckpt["step"] > 20  # the steps reached, not the schedule's nominal count
    assert ckpt["optimizer"]["param_groups"][0]["lr"] <= 0.1 * 1e-3 + 1e-12
    assert not (tmp_path / "best.pt").exists()  # nothing validated: nothing chosen
    with pytest.raises(InputError, match="minutes"):
        train(config(store, tmp_path / "bad", optim={"minutes": 0.0}))


def test_a_budget_spent_between_two_checks_still_ends_with_last_pt(store, tmp_path, monkeypatch):
    """The budget runs out after a step's end-of-run check said it had not (a slow moment on a
    loaded machine, as on a CI run): the run takes one more step and saves it, never stops
    without last.pt. The clock is the test's: no time spent until step 5's check, all of it after."""
    original, spent = trainer._Run.validate_or_save, {"after_step_5": False}

    def check_then_stall(run):
        final = original(run)
        spent["after_step_5"] = run.step >= 5
        return final

    monkeypatch.setattr(trainer._Run, "validate_or_save", check_then_stall)
    monkeypatch.setattr(trainer._Run, "elapsed_s", lambda run: 1e9 if spent["after_step_5"] else 0.0)
    cfg = config(store, tmp_path, optim={"minutes": 1.0, "iterations": 20}, data={"val_split": "none"})
    result = train(cfg)
    assert result.step == 6
    assert _state(tmp_path / "last.pt")["step"] == 6
