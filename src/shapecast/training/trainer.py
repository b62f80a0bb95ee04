"""One trainer for every model: laptop CPU to many GPUs (``torchrun ... -m shapecast train``).

Reproducible and resumable: the model is initialised from ``run.seed``; the batch of step s on
rank r is drawn from a generator seeded by (seed, r, s) alone (``WindowBatchSampler``);
checkpoints hold model, optimiser, scheduler, step and RNG states, so ``resume=True`` continues
bit for bit. Rank 0 validates (``training.validation``, scored by ``shapecast.evaluation``), logs
(TensorBoard + CSV, rewritten atomically with each checkpoint so they always match ``last.pt``)
and writes ``best.pt`` / ``last.pt`` plus ``config.yaml`` in ``run.out_dir``. The pieces: device
and process group (``training.device``), optimiser and lr schedule (``training.optim``), data
(``training.data``), loss (``training.objective``).
"""

from __future__ import annotations

import math
import signal
import threading
import time
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn

from shapecast.data.windows import WindowBatchSampler
from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text
from shapecast.models import build_model, model_class
from shapecast.models.floor import fit_steps
from shapecast.training.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from shapecast.training.config import TrainConfig, config_to_yaml
from shapecast.training.data import TrainData, load_train_data, no_validation
from shapecast.training.device import init_distributed, select_device
from shapecast.training.logs import RunLogs, TrainProgress
from shapecast.training.objective import LossModule, PositionTerm, loss_dim_weights
from shapecast.training.optim import build_optimizer, lr_factor
from shapecast.training.validation import validate

__all__ = ["train", "TrainResult"]

# Settings that may change between a run and its --resume without breaking exactness.
_RESUMABLE_CHANGES = {"optim.iterations", "optim.minutes", "eval.every", "run.log_every", "run.progress", "run.device", "run.num_threads", "run.compile"}


@dataclass
class TrainResult:
    out_dir: Path
    step: int
    best_metric: float
    val: dict[str, float] = field(default_factory=dict)
    zero_velocity: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    interrupted: bool = False


def _resolve_model(config: TrainConfig, input_dim: int, num_actions: int, representation: str = "") -> dict[str, Any]:
    """The model section with everything the data decides filled in, validated by the model's config class."""
    settings = dict(config.model)
    name = settings.pop("name")
    try:
        cls = model_class(name)
    except ValueError as e:
        raise InputError(str(e)) from None
    defaults = {f.name: f.default for f in fields(cls.config_class)}
    settings.update(input_dim=input_dim, past_frames=config.data.past_frames, num_actions=num_actions)
    if settings.get("physics_floor", defaults["physics_floor"]):  # the floor works in the store's geometry
        settings["representation"] = representation
    if "future_frames" in defaults and "future_frames" not in config.model:
        settings["future_frames"] = config.data.future_frames
    try:
        resolved = cls.config_class.from_dict(settings).to_dict()
    except (ValueError, TypeError) as e:
        raise InputError(f"model settings: {e}") from None
    return {"name": name, **resolved}


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def _config_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    a, b = _flatten(old), _flatten(new)
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _resume_state(out_dir: Path, resolved: dict[str, Any], model, optimizer, scheduler) -> dict[str, Any]:
    """Load ``out_dir/last.pt`` into model, optimiser, scheduler and the RNGs; -> the loop's state."""
    ckpt = load_checkpoint(out_dir / "last.pt")
    # Model settings added since the run began (physics_floor, ...) are at their defaults in it.
    began = {**ckpt["train_config"], "model": {**type(model.config)().to_dict(), **ckpt["train_config"]["model"]}}
    changed = [k for k in _config_changes(began, resolved) if k not in _RESUMABLE_CHANGES]
    if changed:
        raise InputError(f"--resume with a different config ({', '.join(changed)}); use a new run.out_dir", out_dir / "last.pt")
    model.load_state_dict(ckpt["model"]["state"])
    optimizer.load_state_dict(ckpt["optimizer"])
    scheduler.load_state_dict(ckpt["scheduler"])
    set_rng_state(ckpt["rng"])
    return {
        "step": int(ckpt["step"]), "best": float(ckpt["best_metric"]), "spent_s": float(ckpt.get("elapsed_s", 0.0)),
        "log_window": ckpt.get("log_window", {"steps": 0, "sums": {}}),
    }  # fmt: skip


def _position_term(config: TrainConfig, data: TrainData) -> PositionTerm | None:
    if not (config.loss.position_weight or config.loss.position_velocity_weight):
        return None
    if not data.rep.rotation_dims:
        raise InputError(f"loss.position_weight needs a representation with rotations; {data.rep.name} holds joint positions already", config.data.store)
    return PositionTerm(data.rep, data.mean, data.std, config.loss.position_weight, config.loss.position_velocity_weight)


def train(config: TrainConfig, resume: bool = False, max_steps: int | None = None) -> TrainResult:
    """Train ``config``; ``resume`` continues from ``run.out_dir/last.pt``; ``max_steps`` stops
    after that many completed steps (the schedule still spans ``optim.iterations``).

    With ``optim.minutes`` the run stops when that much wall-clock time has passed (validation
    included; a resumed run counts the time spent before) and the lr of each step is the schedule's
    at ``iterations * elapsed / budget``: warm-up, milestones and decay spread over the budget."""
    t0 = time.perf_counter()
    rank, world, local_rank = init_distributed()
    device = select_device(config.run.device, local_rank)
    if config.run.num_threads:
        torch.set_num_threads(config.run.num_threads)
    out_dir = Path(config.run.out_dir)
    main = rank == 0

    past = config.data.past_frames
    data = load_train_data(config, device)
    if config.data.use_actions and not data.actions:
        raise InputError("data.use_actions is set but the store has no action labels", config.data.store)
    num_actions = len(data.actions) if config.data.use_actions else 0
    resolved = config.to_dict()
    resolved["model"] = _resolve_model(config, data.rep.dim, num_actions, data.rep.name)
    if config.optim.batch_size % world:
        raise InputError(f"optim.batch_size {config.optim.batch_size} is not divisible by the {world} processes")
    sampler = WindowBatchSampler(data.train, config.optim.batch_size // world, config.run.seed, rank)

    torch.manual_seed(config.run.seed)
    model = build_model(resolved["model"]["name"], {k: v for k, v in resolved["model"].items() if k != "name"})
    if not model.trainable:
        raise InputError(f"model {model.name!r} has no trainable parameters; use Predictor.from_model({model.name!r})")
    if model.floor is not None:  # its start: the step factors that best extrapolate the training motion (resume loads them)
        model.floor.set_normalisation(data.mean, data.std)
        model.floor.set_steps(fit_steps(data.train.raw_sequences(), data.rep.name, model.config.floor_frames))
    model.to(device)
    weights = loss_dim_weights(data.rep, data.constant_dims, config.loss)
    weights_dev = weights.to(device)
    optimizer = build_optimizer(model, config.optim)
    factor = lr_factor(config.schedule, config.optim.iterations)
    budget_s = None if config.optim.minutes is None else 60.0 * config.optim.minutes
    if budget_s is not None and not budget_s > 0:
        raise InputError(f"optim.minutes must be > 0, got {config.optim.minutes}")
    # Under a budget the schedule runs on the budget's fraction spent, not on the step count.
    position = {"step": 0}
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, factor if budget_s is None else lambda _: factor(position["step"]))
    validating = not no_validation(config.data.val_split)

    state = {"step": 0, "best": math.inf, "spent_s": 0.0, "log_window": {"steps": 0, "sums": {}}}
    if resume:
        state = _resume_state(out_dir, resolved, model, optimizer, scheduler)
    start_step, best, spent_before_s = state["step"], state["best"], state["spent_s"]

    positions = _position_term(config, data)
    net: nn.Module = LossModule(model, None if positions is None else positions.to(device))
    if world > 1:
        net = nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
    if config.run.precision not in ("fp32", "bf16"):
        raise InputError(f"run.precision must be fp32 or bf16, got {config.run.precision!r}")
    bf16 = config.run.precision == "bf16"
    if bf16 and device.type == "cpu" and not (torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()):
        # Measured on an AVX2-only CPU (docs/performance.md): the siMLPe-size step took 5-7x as long as in fp32.
        warnings.warn("run.precision bf16 on a CPU without AVX512-BF16 or AMX: bfloat16 is emulated there and slower than fp32", stacklevel=2)
    if config.run.compile:
        # Dynamo notes every lru_cache-wrapped call it traces; ours (skeleton tables, FK's depth
        # levels) are pure functions of constants, so tracing through them gives the same graph.
        warnings.filterwarnings("ignore", message="Dynamo detected a call to a `functools.lru_cache`-wrapped function")
        net = torch.compile(net)

    def run_validation(m, use_actions: bool, on: torch.device) -> dict[str, float]:
        return validate(m, data, use_actions, past, weights, config.eval.horizons_ms, config.eval.batch_size, on)

    zero_velocity: dict[str, float] = {}
    if main and validating:
        zero_velocity = run_validation(build_model("zero_velocity", input_dim=data.rep.dim), False, torch.device("cpu"))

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

    # The loss sums of the current log window: a checkpoint keeps those an interruption cuts, so the resumed logs match.
    running: dict[str, Any] = {k: torch.tensor(v) for k, v in state["log_window"]["sums"].items()}
    window_t, window_steps = time.perf_counter(), state["log_window"]["steps"]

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
            "stats": {"mean": data.mean, "std": data.std},
            "representation": data.rep.name,
            "fps": data.fps,
            "actions": data.actions if config.data.use_actions else [],
            # Trained on canonical SMPL poses: the Predictor brings any input to that form.
            "canonical_smpl": data.canonical_smpl,
            "loss_dims_ignored": [int(i) for i in torch.nonzero(weights == 0).flatten()],
            "log_window": {"steps": window_steps, "sums": {k: float(v) for k, v in running.items()}},
        }
        save_checkpoint(out_dir / "last.pt", payload)
        if improved:
            save_checkpoint(out_dir / "best.pt", payload)
        logs.flush()

    if main and zero_velocity:
        progress.log("zero-velocity on val: " + "  ".join(f"{k}={v:.3f}" for k, v in zero_velocity.items() if k.startswith("euler_")))
    interrupted = {"flag": False}

    def on_sigint(*_):
        # First Ctrl-C: finish the step, save last.pt, stop. Second: stop at once.
        if interrupted["flag"]:
            raise KeyboardInterrupt
        interrupted["flag"] = True

    previous_handler = None
    if main and hasattr(signal, "SIGINT") and threading.current_thread() is threading.main_thread():
        previous_handler = signal.signal(signal.SIGINT, on_sigint)
    if main:
        out_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out_dir / "config.yaml", config_to_yaml(resolved))

    val: dict[str, float] = {}
    step = start_step
    model.train()
    try:
        while step < stop_at:
            if budget_s is not None:
                spent = budget_fraction()
                if spent >= 1.0 and step > start_step:
                    break
                position["step"] = min(round(spent * config.optim.iterations), config.optim.iterations)
            drawn = sampler.batch(step)
            action = drawn["action"] if config.data.use_actions else None
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                loss, terms = net(drawn["past"], drawn["future"], action, weights_dev, drawn.get("betas"))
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
                    val = run_validation(model, config.data.use_actions, device)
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
