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
from shapecast.device import select_device
from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text
from shapecast.forecast.checkpoint import load_checkpoint, save_checkpoint
from shapecast.models import build_model, model_class
from shapecast.models.floor import fit_steps
from shapecast.training.config import TrainConfig, config_to_yaml
from shapecast.training.data import TrainData, load_train_data, no_validation
from shapecast.training.device import init_distributed
from shapecast.training.logs import RunLogs, TrainProgress
from shapecast.training.objective import LossModule, PositionTerm, loss_dim_weights
from shapecast.training.optim import build_optimizer, lr_factor
from shapecast.training.rng import rng_state, set_rng_state
from shapecast.training.validation import validate

__all__ = ["train", "TrainResult"]

# Settings that may change between a run and its --resume without breaking exactness.
_RESUMABLE_CHANGES = {
    "optim.iterations",
    "optim.minutes",
    "eval.every",
    "run.log_every",
    "run.progress",
    "run.device",
    "run.num_threads",
    "run.compile",
}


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
        raise InputError(
            f"--resume with a different config ({', '.join(changed)}); use a new run.out_dir", out_dir / "last.pt"
        )
    model.load_state_dict(ckpt["model"]["state"])
    optimizer.load_state_dict(ckpt["optimizer"])
    scheduler.load_state_dict(ckpt["scheduler"])
    set_rng_state(ckpt["rng"])
    return {
        "step": int(ckpt["step"]),
        "best": float(ckpt["best_metric"]),
        "spent_s": float(ckpt.get("elapsed_s", 0.0)),
        "log_window": ckpt.get("log_window", {"steps": 0, "sums": {}}),
    }


def _position_term(config: TrainConfig, data: TrainData) -> PositionTerm | None:
    if not (config.loss.position_weight or config.loss.position_velocity_weight):
        return None
    if not data.rep.rotation_dims:
        raise InputError(
            f"loss.position_weight needs a representation with rotations; {data.rep.name} holds joint positions "
            "already",
            config.data.store,
        )
    loss = config.loss
    return PositionTerm(
        data.rep, data.mean, data.std, loss.position_weight, loss.position_velocity_weight, loss.early_frames_power
    )


def train(config: TrainConfig, resume: bool = False, max_steps: int | None = None) -> TrainResult:
    """Train ``config``; ``resume`` continues from ``run.out_dir/last.pt``; ``max_steps`` stops
    after that many completed steps (the schedule still spans ``optim.iterations``).

    With ``optim.minutes`` the run stops when that much wall-clock time has passed (validation
    included; a resumed run counts the time spent before) and the lr of each step is the schedule's
    at ``iterations * elapsed / budget``: warm-up, milestones and decay spread over the budget."""
    t0 = time.perf_counter()
    run = _Run(config, resume, max_steps)
    previous_handler = run.start()
    try:
        run.loop()
    finally:
        run.progress.close()
        run.logs.close()
        if previous_handler is not None:
            signal.signal(signal.SIGINT, previous_handler)
    if run.world > 1:
        dist.barrier()
    return TrainResult(
        run.out_dir, run.step, run.best, run.val, run.zero_velocity, time.perf_counter() - t0, run.interrupted
    )


class _Run:
    """One training run: set up once (``__init__``, ``start``), then ``loop`` over ``train_step``,
    ``log_step`` and ``validate_or_save``; ``save`` writes last.pt (and best.pt) on rank 0."""

    def __init__(self, config: TrainConfig, resume: bool, max_steps: int | None):
        self.config = config
        self.rank, self.world, local_rank = init_distributed()
        self.device = select_device(config.run.device, local_rank)
        if config.run.num_threads:
            torch.set_num_threads(config.run.num_threads)
        self.out_dir = Path(config.run.out_dir)
        self.main = self.rank == 0
        self.data = data = load_train_data(config, self.device)
        if config.data.use_actions and not data.actions:
            raise InputError("data.use_actions is set but the store has no action labels", config.data.store)
        self.resolved = config.to_dict()
        self.resolved["model"] = _resolve_model(
            config, data.rep.dim, len(data.actions) if config.data.use_actions else 0, data.rep.name
        )
        if config.optim.batch_size % self.world:
            raise InputError(
                f"optim.batch_size {config.optim.batch_size} is not divisible by the {self.world} processes"
            )
        self.sampler = WindowBatchSampler(data.train, config.optim.batch_size // self.world, config.run.seed, self.rank)
        self.model = _build_model(config, self.resolved["model"], data, self.device)
        self.weights = loss_dim_weights(data.rep, data.constant_dims, config.loss)
        self.weights_dev = self.weights.to(self.device)
        self.optimizer = build_optimizer(self.model, config.optim)
        self.budget_s, self.position, self.scheduler = _schedule(config, self.optimizer)
        self.validating = not no_validation(config.data.val_split)
        state = {"step": 0, "best": math.inf, "spent_s": 0.0, "log_window": {"steps": 0, "sums": {}}}
        if resume:
            state = _resume_state(self.out_dir, self.resolved, self.model, self.optimizer, self.scheduler)
        self.start_step, self.best, self.spent_before_s = state["step"], state["best"], state["spent_s"]
        self.net, self.bf16 = _network(config, self.model, _position_term(config, data), self.device, self.world)
        self.zero_velocity: dict[str, float] = {}
        if self.main and self.validating:
            self.zero_velocity = self.validation(
                build_model("zero_velocity", input_dim=data.rep.dim), False, torch.device("cpu")
            )
        self.logs = RunLogs(self.out_dir, self.start_step, self.main, self.zero_velocity)
        stop_at = config.optim.iterations if self.budget_s is None else math.inf
        self.stop_at = stop_at if max_steps is None else min(max_steps, stop_at)
        self.progress = TrainProgress(self.main and config.run.progress, config.optim.iterations, self.start_step)
        self.loop_t0 = time.perf_counter()
        # The loss sums of the current log window: a checkpoint keeps those an interruption cuts, so the resumed logs
        # match.
        self.running: dict[str, Any] = {k: torch.tensor(v) for k, v in state["log_window"]["sums"].items()}
        self.window_t, self.window_steps = time.perf_counter(), state["log_window"]["steps"]
        self.step, self.val, self.interrupted = self.start_step, {}, False

    def validation(self, model: nn.Module, use_actions: bool, on: torch.device) -> dict[str, float]:
        c = self.config
        return validate(
            model, self.data, use_actions, c.data.past_frames, self.weights, c.eval.horizons_ms, c.eval.batch_size, on
        )

    def elapsed_s(self) -> float:
        return self.spent_before_s + time.perf_counter() - self.loop_t0

    def budget_fraction(self) -> float:
        """Rank 0's share of the budget spent, the same on every rank."""
        spent = torch.tensor([self.elapsed_s() / self.budget_s])
        if self.world > 1:
            dist.broadcast(spent, 0)
        return float(spent)

    def start(self):
        """The zero-velocity line, the Ctrl-C handler, out_dir and config.yaml -> the previous handler (or None)."""
        if self.main and self.zero_velocity:
            self.progress.log(
                "zero-velocity on val: "
                + "  ".join(f"{k}={v:.3f}" for k, v in self.zero_velocity.items() if k.startswith("euler_"))
            )

        def on_sigint(*_):
            # First Ctrl-C: finish the step, save last.pt, stop. Second: stop at once.
            if self.interrupted:
                raise KeyboardInterrupt
            self.interrupted = True

        previous_handler = None
        if self.main and hasattr(signal, "SIGINT") and threading.current_thread() is threading.main_thread():
            previous_handler = signal.signal(signal.SIGINT, on_sigint)
        if self.main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_text(self.out_dir / "config.yaml", config_to_yaml(self.resolved))
        return previous_handler

    def loop(self) -> None:
        iterations = self.config.optim.iterations
        self.model.train()
        while self.step < self.stop_at:
            if self.budget_s is not None:
                # The run ends in validate_or_save, which saves: a budget found spent here (time passed
                # since that check) still gets this step, never a stop without last.pt.
                self.position["step"] = min(round(self.budget_fraction() * iterations), iterations)
            self.train_step()
            self.log_step()
            final = self.validate_or_save()
            if self.world > 1:
                flag = torch.tensor([float(self.interrupted)])
                dist.all_reduce(flag, op=dist.ReduceOp.MAX)
                self.interrupted = bool(flag.item())
            if self.interrupted and not final:
                self.save(None)
                self.progress.log(
                    f"interrupted: saved {self.out_dir / 'last.pt'} at step {self.step}; continue with --resume"
                )
                break
            if final:
                break

    def train_step(self) -> None:
        """One optimiser step on the batch of this step; its loss terms join the log window."""
        c = self.config
        drawn = self.sampler.batch(self.step)
        action = drawn["action"] if c.data.use_actions else None
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            loss, terms = self.net(drawn["past"], drawn["future"], action, self.weights_dev, drawn.get("betas"))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if c.optim.clip_grad_norm:
            terms["grad_norm"] = nn.utils.clip_grad_norm_(self.model.parameters(), c.optim.clip_grad_norm).detach()
        self.optimizer.step()
        self.scheduler.step()
        self.step += 1
        self.window_steps += 1
        for k, v in {"loss": loss.detach(), **terms}.items():
            self.running[k] = self.running.get(k, 0.0) + v.float()

    def log_step(self) -> None:
        """Every ``run.log_every`` steps (and the last): the window's mean terms to the logs and the bar."""
        step, at = self.step, self.position["step"] if self.budget_s is not None else self.step
        if not (step % self.config.run.log_every == 0 or step == self.config.optim.iterations):
            self.progress.update(at)
            return
        now = time.perf_counter()
        speed = self.window_steps / max(now - self.window_t, 1e-9)
        values = {k: float(v) / self.window_steps for k, v in self.running.items()}
        values.update(lr=self.optimizer.param_groups[0]["lr"], it_per_s=speed)
        self.logs.add("train", step, values)
        self.progress.update(at, values["loss"], values["lr"], speed)
        self.running, self.window_t, self.window_steps = {}, now, 0
        if not math.isfinite(values["loss"]):
            raise RuntimeError(
                f"training loss became {values['loss']} at step {step}; lower optim.lr or set optim.clip_grad_norm"
            )

    def validate_or_save(self) -> bool:
        """Validate and save where due, save where the run ends -> whether it ends after this step."""
        c, step = self.config, self.step
        # Under a budget the last step is the one after which the budget is spent.
        budget_spent = self.budget_s is not None and self.budget_fraction() >= 1.0
        final = step == self.stop_at or budget_spent
        if self.validating and (
            step % c.eval.every == 0 or (self.budget_s is None and step == c.optim.iterations) or budget_spent
        ):
            if self.main:
                self.val = self.validation(self.model, c.data.use_actions, self.device)
                self.logs.add("val", step, self.val)
                self.progress.log(f"step {step}: val " + "  ".join(f"{k}={v:.4f}" for k, v in self.val.items()))
            self.save(self.val)
        elif final or (not self.validating and step % c.eval.every == 0):
            self.save(None)
        return final

    def save(self, val: dict[str, float] | None) -> None:
        """last.pt (and best.pt where ``val`` improves on the best) and the logs, on rank 0."""
        if not self.main:
            return
        improved = val is not None and val["euler_mean"] < self.best
        if improved:
            self.best = val["euler_mean"]
        model, data = self.model, self.data
        payload = {
            "model": {"name": model.name, "config": model.config.to_dict(), "state": model.state_dict()},
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "step": self.step,
            "elapsed_s": self.elapsed_s(),
            "best_metric": self.best,
            "val": val or {},
            "rng": rng_state(),
            "train_config": self.resolved,
            "stats": {"mean": data.mean, "std": data.std},
            "representation": data.rep.name,
            "fps": data.fps,
            "actions": data.actions if self.config.data.use_actions else [],
            # Trained on canonical SMPL poses: the Predictor brings any input to that form.
            "canonical_smpl": data.canonical_smpl,
            "loss_dims_ignored": [int(i) for i in torch.nonzero(self.weights == 0).flatten()],
            "log_window": {"steps": self.window_steps, "sums": {k: float(v) for k, v in self.running.items()}},
        }
        save_checkpoint(self.out_dir / "last.pt", payload)
        if improved:
            save_checkpoint(self.out_dir / "best.pt", payload)
        self.logs.flush()


def _build_model(config: TrainConfig, settings: dict[str, Any], data: TrainData, device: torch.device) -> nn.Module:
    """The resolved model section's model, initialised from ``run.seed``, its physics floor (if
    any) fitted to the training motion (a resume loads it), on ``device``."""
    torch.manual_seed(config.run.seed)
    model = build_model(settings["name"], {k: v for k, v in settings.items() if k != "name"})
    if not model.trainable:
        raise InputError(f"model {model.name!r} has no trainable parameters; use Predictor.from_model({model.name!r})")
    if (
        model.floor is not None
    ):  # its start: the step factors that best extrapolate the training motion (resume loads them)
        model.floor.set_normalisation(data.mean, data.std)
        model.floor.set_steps(fit_steps(data.train.raw_sequences(), data.rep.name, model.config.floor_frames))
    return model.to(device)


def _schedule(config: TrainConfig, optimizer) -> tuple[float | None, dict[str, int], torch.optim.lr_scheduler.LambdaLR]:
    """-> (the budget in seconds or None, the schedule's position {"step": ...}, the lr scheduler).
    Under a budget the schedule runs on the budget's fraction spent (the loop sets the position),
    not on the step count."""
    factor = lr_factor(config.schedule, config.optim.iterations)
    budget_s = None if config.optim.minutes is None else 60.0 * config.optim.minutes
    if budget_s is not None and not budget_s > 0:
        raise InputError(f"optim.minutes must be > 0, got {config.optim.minutes}")
    position = {"step": 0}
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, factor if budget_s is None else lambda _: factor(position["step"])
    )
    return budget_s, position, scheduler


def _network(
    config: TrainConfig, model: nn.Module, positions: PositionTerm | None, device: torch.device, world: int
) -> tuple[nn.Module, bool]:
    """The module a step runs (model and loss; DDP over ``world`` processes; compiled with
    ``run.compile``) and whether it runs in bfloat16."""
    net: nn.Module = LossModule(model, None if positions is None else positions.to(device))
    if world > 1:
        net = nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
    if config.run.precision not in ("fp32", "bf16"):
        raise InputError(f"run.precision must be fp32 or bf16, got {config.run.precision!r}")
    bf16 = config.run.precision == "bf16"
    if (
        bf16
        and device.type == "cpu"
        and not (torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    ):
        # Measured on an AVX2-only CPU (docs/performance.md): the siMLPe-size step took 5-7x as long as in fp32.
        warnings.warn(
            "run.precision bf16 on a CPU without AVX512-BF16 or AMX: bfloat16 is emulated there and slower than fp32",
            stacklevel=4,
        )
    if config.run.compile:
        # Dynamo notes every lru_cache-wrapped call it traces; ours (skeleton tables, FK's depth
        # levels) are pure functions of constants, so tracing through them gives the same graph.
        warnings.filterwarnings("ignore", message="Dynamo detected a call to a `functools.lru_cache`-wrapped function")
        net = torch.compile(net)
    return net, bf16
