"""One trainer for every model: laptop CPU to many GPUs (``torchrun ... -m shapecast train``).

Reproducible and resumable: the model is initialised from ``run.seed``; the batch of step s on
rank r is drawn from a generator seeded by (seed, r, s) alone; checkpoints hold model, optimiser,
scheduler, step and RNG states, so ``resume=True`` continues bit for bit. Rank 0 validates, logs
(TensorBoard + CSV, rewritten atomically with each checkpoint so they always match ``last.pt``)
and writes ``best.pt`` / ``last.pt`` plus ``config.yaml`` in ``run.out_dir``.
"""

from __future__ import annotations

import math
import os
import signal
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from shapecast.data.augment import Augmentation
from shapecast.data.store import Store
from shapecast.data.windows import WindowDataset, parse_subsample
from shapecast.errors import InputError
from shapecast.evaluation.metrics import euler_error
from shapecast.fileio import atomic_write_text
from shapecast.models import build_model, model_class
from shapecast.models.base import MotionModel, weighted_mse
from shapecast.training.objective import PositionTerm
from shapecast.training.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from shapecast.training.config import TrainConfig, config_to_yaml
from shapecast.training.logs import RunLogs, TrainProgress

__all__ = ["train", "TrainResult", "select_device", "lr_factor", "loss_dim_weights", "horizon_frames"]

# Settings that may change between a run and its --resume without breaking exactness.
_RESUMABLE_CHANGES = {"optim.iterations", "optim.minutes", "eval.every", "run.log_every", "run.progress", "run.device", "run.num_threads"}


@dataclass
class TrainResult:
    out_dir: Path
    step: int
    best_metric: float
    val: dict[str, float] = field(default_factory=dict)
    zero_velocity: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    interrupted: bool = False


def select_device(name: str = "auto", local_rank: int = 0) -> torch.device:
    """auto: cuda (this rank's GPU) if present, else mps, else cpu."""
    if name != "auto":
        try:
            device = torch.device(name)
        except RuntimeError:
            raise InputError(f"unknown device {name!r} (auto, cpu, cuda, cuda:N, mps)") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise InputError(f"device {name!r}: this machine has no CUDA GPU (use cpu or auto)")
        if device.type == "mps" and not _mps_available():
            raise InputError(f"device {name!r}: MPS is not available here (use cpu or auto)")
        return device
    if torch.cuda.is_available():
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    if _mps_available():
        return torch.device("mps")
    return torch.device("cpu")


def _mps_available() -> bool:
    return getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available()


def lr_factor(schedule, iterations: int):
    """-> f(step) multiplying the base lr after ``step`` completed optimiser steps."""
    kind = schedule.kind
    if kind == "constant":
        return lambda step: 1.0
    if kind == "constant_then_linear":
        decay = max(iterations - schedule.constant_steps, 1)
        return lambda step: 1.0 if step < schedule.constant_steps else max(0.0, 1.0 - (step - schedule.constant_steps) / decay)
    if kind == "step":
        return lambda step: schedule.gamma ** (step // schedule.step_every)
    if kind == "piecewise":
        if len(schedule.milestones) != len(schedule.factors):
            raise InputError("schedule.milestones and schedule.factors must have the same length")
        pairs = sorted(zip(schedule.milestones, schedule.factors))
        return lambda step: next((f for m, f in reversed(pairs) if step >= m), 1.0)
    raise InputError(f"unknown schedule.kind {kind!r} (constant, constant_then_linear, step, piecewise)")


def _optimizer(model: nn.Module, optim) -> torch.optim.Optimizer:
    params = [p for p in model.parameters() if p.requires_grad]
    name = optim.optimizer.lower()
    if name == "adam":
        return torch.optim.Adam(params, lr=optim.lr, betas=tuple(optim.betas), weight_decay=optim.weight_decay)
    if name == "adamw":
        return torch.optim.AdamW(params, lr=optim.lr, betas=tuple(optim.betas), weight_decay=optim.weight_decay)
    if name == "sgd":
        return torch.optim.SGD(params, lr=optim.lr, momentum=optim.momentum, weight_decay=optim.weight_decay)
    raise InputError(f"unknown optim.optimizer {optim.optimizer!r} (adam, adamw, sgd)")


def loss_dim_weights(representation, constant_dims: torch.Tensor, loss_config) -> torch.Tensor:
    """(D,) 1 for columns in the loss, 0 for those the config leaves out."""
    w = torch.ones(representation.dim)
    if loss_config.zero_root_orientation:
        w[list(representation.root_orientation_dims)] = 0
    if loss_config.zero_translation and representation.translation_dims:
        w[list(representation.translation_dims)] = 0
    if loss_config.ignore_constant_dims:
        w[constant_dims] = 0
    return w


def no_validation(split: str) -> bool:
    return split.strip().lower() in ("", "none")


def horizon_frames(horizons_ms: list[int], fps: float, frames: int) -> dict[int, int]:
    """{ms: 0-based predicted frame} for the horizons within ``frames`` (80 ms at 25 fps -> 1)."""
    out = {}
    for ms in horizons_ms:
        k = round(ms * fps / 1000.0) - 1
        if 0 <= k < frames:
            out[ms] = k
    return out


def _resolve_model(config: TrainConfig, input_dim: int, num_actions: int) -> dict[str, Any]:
    """The model section with everything the data decides filled in, validated by the model's config class."""
    settings = dict(config.model)
    name = settings.pop("name")
    try:
        cls = model_class(name)
    except ValueError as e:
        raise InputError(str(e)) from None
    known = {f.name for f in fields(cls.config_class)}
    settings.update(input_dim=input_dim, past_frames=config.data.past_frames, num_actions=num_actions)
    if "future_frames" in known and "future_frames" not in config.model:
        settings["future_frames"] = config.data.future_frames
    try:
        resolved = cls.config_class.from_dict(settings).to_dict()
    except (ValueError, TypeError) as e:
        raise InputError(f"model settings: {e}") from None
    return {"name": name, **resolved}


class _LossModule(nn.Module):
    """Routes ``model.loss`` (with the position terms, when on) through ``forward`` so
    DistributedDataParallel sees the computation."""

    def __init__(self, model: MotionModel, positions: PositionTerm | None):
        super().__init__()
        self.model = model
        self.positions = positions

    def forward(self, past, future, action, dim_weights, betas):
        term = None
        if self.positions is not None:
            def term(pred):
                return self.positions(pred, future, past[:, -1:], betas)
        return self.model.loss(past, future, action, dim_weights, term)


def _step_seed(seed: int, rank: int, step: int) -> int:
    return int(np.random.SeedSequence([seed, rank, step]).generate_state(1, np.uint64)[0] >> 1)


def draw_batch(dataset: WindowDataset, seed: int, rank: int, step: int, batch: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """The training batch of ``step`` on ``rank``: windows (B, T_in + T_out, D), action ids (B,),
    betas (B, 10) of SMPL stores (else None).

    A function of (seed, rank, step) only: the dataset's augmentation (time reversal, mirror,
    speed) draws from the same per-step generator as the windows."""
    generator = torch.Generator(device=dataset.device).manual_seed(_step_seed(seed, rank, step))
    drawn = dataset.draw(batch, generator)
    return torch.cat([drawn["past"], drawn["future"]], dim=1), drawn["action"], drawn.get("betas")


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def _config_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    a, b = _flatten(old), _flatten(new)
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


@torch.no_grad()
def _validate(model, windows, actions, use_actions, past, weights, mean, std, rep, fps, horizons_ms, batch, device) -> dict[str, float]:
    """Normalised MSE and Euler errors (the Euler protocol of Martinez et al. 2017, averaged over
    actions) of ``model`` on fixed windows (N, past + F, D). Joint-position representations (no
    rotations) get MPJPE in mm instead (``mpjpe_mm_<ms>ms``, ``mpjpe_mm_mean``), over the joints
    the evaluation scores; ``euler_mean``, the key best.pt is chosen by, then holds ``mpjpe_mm_mean``."""
    from shapecast.evaluation.metrics import mpjpe_mm

    was_training = model.training
    model.eval()
    preds = []
    for i in range(0, windows.shape[0], batch):
        w = windows[i : i + batch].to(device)
        a = actions[i : i + batch].to(device) if use_actions else None
        preds.append(model(w[:, :past], w.shape[1] - past, a).float().cpu())
    model.train(was_training)
    pred, gt = torch.cat(preds), windows[:, past:]
    out = {"loss": float(weighted_mse(pred, gt, weights))}
    if rep.rotation_dims:
        metric = "euler"
        ignored = list(rep.translation_dims) + list(rep.root_orientation_dims)
        err = euler_error(pred * std + mean, gt * std + mean, rep.rotation_start, ignored)  # (N, F)
    else:
        metric = "mpjpe_mm"
        err = mpjpe_mm(rep.full_joints_m(pred * std + mean), rep.full_joints_m(gt * std + mean))  # (N, F)
    per_action = torch.stack([err[actions == a].mean(0) for a in actions.unique()])  # (A, F)
    avg = per_action.mean(0)
    for ms, k in horizon_frames(horizons_ms, fps, gt.shape[1]).items():
        out[f"{metric}_{ms}ms"] = float(avg[k])
    out[f"{metric}_mean"] = float(np.mean([v for k, v in out.items() if k.startswith(f"{metric}_")]))
    out.setdefault("euler_mean", out[f"{metric}_mean"])
    return out


@dataclass
class _Data:
    """train: the training windows; val_windows (N, T_in + F, D) / val_actions (N,): the fixed
    validation windows (normalised); the store's metadata; mean / std: the normalisation used
    (the store's statistics, std floored by ``data.std_floor``)."""

    train: WindowDataset
    val_windows: torch.Tensor
    val_actions: torch.Tensor
    rep: Any
    fps: float
    mean: torch.Tensor
    std: torch.Tensor
    constant_dims: torch.Tensor
    actions: list[str]
    canonical_smpl: bool


def _load_data(config: TrainConfig, device: torch.device) -> _Data:
    d = config.data
    try:
        stride = parse_subsample(d.subsample)[1]
    except ValueError as e:
        raise InputError(str(e)) from None
    try:
        augment = Augmentation(d.time_reversal, d.mirror, None if d.speed is None else tuple(d.speed))
    except ValueError as e:
        raise InputError(f"data: {e}") from None
    inputs = {"std_floor": d.std_floor, "canonical_yaw": d.canonical_yaw}
    with Store(d.store) as store:
        train = WindowDataset(store, d.train_split, d.past_frames, d.future_frames, subsample=d.subsample,
                              weighting=d.weighting, augment=augment, seed=config.run.seed, device=device, **inputs)
        if no_validation(d.val_split):
            windows, val_actions = torch.zeros(0, d.past_frames + config.eval.future_frames, store.rep.dim), torch.zeros(0, dtype=torch.long)
        else:
            # Validation windows do not depend on how training samples: every window equally likely,
            # not augmented, but normalised and canonicalised as the model's inputs are.
            val = WindowDataset(store, d.val_split, d.past_frames, config.eval.future_frames, subsample=d.subsample, **inputs)
            batch = val.draw(config.eval.windows, torch.Generator().manual_seed(config.eval.seed))
            windows, val_actions = torch.cat([batch["past"], batch["future"]], dim=1), batch["action"]
        return _Data(
            train, windows, val_actions, store.rep, store.fps / stride,
            train.mean, train.std, torch.as_tensor(store.constant_dims), list(store.actions), store.canonical_smpl,
        )


def _init_distributed() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment; starts the process group."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return 0, 1, 0
    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), world, int(os.environ.get("LOCAL_RANK", "0"))


def train(config: TrainConfig, resume: bool = False, max_steps: int | None = None) -> TrainResult:
    """Train ``config``; ``resume`` continues from ``run.out_dir/last.pt``; ``max_steps`` stops
    after that many completed steps (the schedule still spans ``optim.iterations``).

    With ``optim.minutes`` the run stops when that much wall-clock time has passed (validation
    included; a resumed run counts the time spent before) and the lr of each step is the schedule's
    at ``iterations * elapsed / budget``: warm-up, milestones and decay spread over the budget."""
    t0 = time.perf_counter()
    rank, world, local_rank = _init_distributed()
    device = select_device(config.run.device, local_rank)
    if config.run.num_threads:
        torch.set_num_threads(config.run.num_threads)
    out_dir = Path(config.run.out_dir)
    main = rank == 0

    past = config.data.past_frames
    data = _load_data(config, device)
    rep, fps, mean, std, actions = data.rep, data.fps, data.mean, data.std, data.actions
    val_windows, val_actions = data.val_windows, data.val_actions
    if config.data.use_actions and not actions:
        raise InputError("data.use_actions is set but the store has no action labels", config.data.store)
    num_actions = len(actions) if config.data.use_actions else 0
    resolved = config.to_dict()
    resolved["model"] = _resolve_model(config, rep.dim, num_actions)
    if config.optim.batch_size % world:
        raise InputError(f"optim.batch_size {config.optim.batch_size} is not divisible by the {world} processes")
    per_rank_batch = config.optim.batch_size // world

    torch.manual_seed(config.run.seed)
    model = build_model(resolved["model"]["name"], {k: v for k, v in resolved["model"].items() if k != "name"})
    if not model.trainable:
        raise InputError(f"model {model.name!r} has no trainable parameters; use Predictor.from_model({model.name!r})")
    model.to(device)
    weights = loss_dim_weights(rep, data.constant_dims, config.loss)
    weights_dev = weights.to(device)
    optimizer = _optimizer(model, config.optim)
    factor = lr_factor(config.schedule, config.optim.iterations)
    budget_s = None if config.optim.minutes is None else 60.0 * config.optim.minutes
    if budget_s is not None and not budget_s > 0:
        raise InputError(f"optim.minutes must be > 0, got {config.optim.minutes}")
    # Under a budget the schedule runs on the budget's fraction spent, not on the step count.
    position = {"step": 0}
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, factor if budget_s is None else lambda _: factor(position["step"]))
    validating = not no_validation(config.data.val_split)

    start_step, best, spent_before_s = 0, math.inf, 0.0
    log_window: dict[str, Any] = {"steps": 0, "sums": {}}
    if resume:
        ckpt = load_checkpoint(out_dir / "last.pt")
        changed = [k for k in _config_changes(ckpt["train_config"], resolved) if k not in _RESUMABLE_CHANGES]
        if changed:
            raise InputError(f"--resume with a different config ({', '.join(changed)}); use a new run.out_dir", out_dir / "last.pt")
        model.load_state_dict(ckpt["model"]["state"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        start_step, best = int(ckpt["step"]), float(ckpt["best_metric"])
        spent_before_s = float(ckpt.get("elapsed_s", 0.0))
        set_rng_state(ckpt["rng"])
        log_window = ckpt.get("log_window", {"steps": 0, "sums": {}})

    positions = None
    if config.loss.position_weight or config.loss.position_velocity_weight:
        if not rep.rotation_dims:
            raise InputError(f"loss.position_weight needs a representation with rotations; {rep.name} holds joint positions already", config.data.store)
        positions = PositionTerm(rep, mean, std, config.loss.position_weight, config.loss.position_velocity_weight).to(device)
    net: nn.Module = _LossModule(model, positions)
    if world > 1:
        net = nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)

    def validate() -> dict[str, float]:
        return _validate(model, val_windows, val_actions, config.data.use_actions, past, weights, mean, std, rep, fps,
                         config.eval.horizons_ms, config.eval.batch_size, device)

    zero_velocity: dict[str, float] = {}
    if main and validating:
        zv = build_model("zero_velocity", input_dim=rep.dim)
        zero_velocity = _validate(zv, val_windows, val_actions, False, past, weights, mean, std, rep, fps,
                                  config.eval.horizons_ms, config.eval.batch_size, torch.device("cpu"))

    def save(step: int, val: dict[str, float] | None) -> None:
        nonlocal best
        if not main:
            return
        improved = val is not None and val["euler_mean"] < best
        if improved:
            best = val["euler_mean"]
        payload = {
            "model": {"name": model.name, "config": model.config.to_dict(), "state": model.state_dict()},
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "step": step,
            "elapsed_s": elapsed_s(),
            "best_metric": best,
            "val": val or {},
            "rng": rng_state(),
            "train_config": resolved,
            "stats": {"mean": mean, "std": std},
            "representation": rep.name,
            "fps": fps,
            "actions": actions if config.data.use_actions else [],
            # Trained on canonical SMPL poses: the Predictor brings any input to that form.
            "canonical_smpl": data.canonical_smpl,
            "loss_dims_ignored": [int(i) for i in torch.nonzero(weights == 0).flatten()],
            # The loss sums of a log window cut by an interruption, so the resumed logs match.
            "log_window": {"steps": window_steps, "sums": {k: float(v) for k, v in running.items()}},
        }
        save_checkpoint(out_dir / "last.pt", payload)
        if improved:
            save_checkpoint(out_dir / "best.pt", payload)
        logs.flush()

    logs = RunLogs(out_dir, start_step, main, zero_velocity)
    stop_at = config.optim.iterations if budget_s is None else math.inf
    stop_at = stop_at if max_steps is None else min(max_steps, stop_at)
    progress = TrainProgress(main and config.run.progress, config.optim.iterations, start_step)
    loop_t0 = time.perf_counter()

    def elapsed_s() -> float:
        return spent_before_s + time.perf_counter() - loop_t0

    def budget_fraction() -> float:
        """Rank 0's share of the budget spent, the same on every rank."""
        spent = torch.tensor([elapsed_s() / budget_s])
        if world > 1:
            dist.broadcast(spent, 0)
        return float(spent)
    if main and zero_velocity:
        progress.log("zero-velocity on val: " + "  ".join(f"{k}={v:.3f}" for k, v in zero_velocity.items() if k.startswith("euler_")))
    interrupted = {"flag": False}

    def on_sigint(*_):
        # First Ctrl-C: finish the step, save last.pt, stop. Second: stop at once.
        if interrupted["flag"]:
            raise KeyboardInterrupt
        interrupted["flag"] = True

    previous_handler = None
    if main and hasattr(signal, "SIGINT") and _in_main_thread():
        previous_handler = signal.signal(signal.SIGINT, on_sigint)
    if main:
        out_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out_dir / "config.yaml", config_to_yaml(resolved))

    val: dict[str, float] = {}
    running: dict[str, Any] = {k: torch.tensor(v) for k, v in log_window["sums"].items()}
    window_t, window_steps = time.perf_counter(), log_window["steps"]
    step = start_step
    model.train()
    try:
        while step < stop_at:
            if budget_s is not None:
                spent = budget_fraction()
                if spent >= 1.0 and step > start_step:
                    break
                position["step"] = min(round(spent * config.optim.iterations), config.optim.iterations)
            windows, action_ids, betas = draw_batch(data.train, config.run.seed, rank, step, per_rank_batch)
            action = action_ids if config.data.use_actions else None
            loss, terms = net(windows[:, :past], windows[:, past:], action, weights_dev, betas)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.optim.clip_grad_norm:
                terms["grad_norm"] = nn.utils.clip_grad_norm_(model.parameters(), config.optim.clip_grad_norm).detach()
            optimizer.step()
            scheduler.step()
            step += 1
            window_steps += 1
            for k, v in {"loss": loss.detach(), **terms}.items():
                running[k] = running.get(k, 0.0) + v.float()

            if step % config.run.log_every == 0 or step == config.optim.iterations:
                now = time.perf_counter()
                speed = window_steps / max(now - window_t, 1e-9)
                values = {k: float(v) / window_steps for k, v in running.items()}
                values.update(lr=optimizer.param_groups[0]["lr"], it_per_s=speed)
                logs.add("train", step, values)
                progress.update(position["step"] if budget_s is not None else step, values["loss"], values["lr"], speed)
                running, window_t, window_steps = {}, now, 0
                if not math.isfinite(values["loss"]):
                    raise RuntimeError(f"training loss became {values['loss']} at step {step}; lower optim.lr or set optim.clip_grad_norm")
            else:
                progress.update(position["step"] if budget_s is not None else step)

            # Under a budget the last step is the one after which the budget is spent.
            budget_spent = budget_s is not None and budget_fraction() >= 1.0
            final = step == stop_at or budget_spent
            if validating and (step % config.eval.every == 0 or (budget_s is None and step == config.optim.iterations) or budget_spent):
                if main:
                    val = validate()
                    logs.add("val", step, val)
                    progress.log(f"step {step}: val " + "  ".join(f"{k}={v:.4f}" for k, v in val.items()))
                save(step, val)
            elif final or (not validating and step % config.eval.every == 0):
                save(step, None)
            if world > 1:
                flag = torch.tensor([float(interrupted["flag"])])
                dist.all_reduce(flag, op=dist.ReduceOp.MAX)
                interrupted["flag"] = bool(flag.item())
            if interrupted["flag"] and not final:
                save(step, None)
                progress.log(f"interrupted: saved {out_dir / 'last.pt'} at step {step}; continue with --resume")
                break
            if final:
                break
    finally:
        progress.close()
        logs.close()
        if previous_handler is not None:
            signal.signal(signal.SIGINT, previous_handler)
    if world > 1:
        dist.barrier()
    return TrainResult(out_dir, step, best, val, zero_velocity, time.perf_counter() - t0, interrupted["flag"])


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
