"""Training configuration: nested dataclasses of plain types, read from YAML, overridden by
``--set section.key=value``, and saved fully resolved next to every checkpoint."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import yaml

from shapecast.errors import InputError
from shapecast.fileio import read_yaml

__all__ = [
    "DataConfig",
    "OptimConfig",
    "ScheduleConfig",
    "LossConfig",
    "EvalConfig",
    "RunConfig",
    "TrainConfig",
    "load_config",
    "apply_overrides",
    "budget_run_overrides",
]


@dataclass
class DataConfig:
    """store: packed HDF5 store (architecture.md). past_frames / future_frames: the training
    window (observed + supervised frames). subsample: none | even | odd | window-N (thesis 4.3.1.2),
    applied when windows are cut. weighting: windows (every window equally likely) | sequence (a
    sequence uniformly, then a window in it: Martinez, the thesis). time_reversal: flip half of the
    training windows in time (siMLPe). use_actions: feed the action one-hot (MA).

    Robust inputs and augmentation (docs/models.md); the defaults keep the published recipes as
    they are: std_floor: > 0 normalises each joint by one scale, at least this many radians (root
    translation columns: at least 0.1 m), stored in the checkpoint; 0 is the store's per-column
    std. canonical_yaw: turn every window (and, in ``Predictor``, every input) about the vertical
    so that the last observed frame faces heading 0 (smpl72). mirror: probability of training on a
    window's left/right mirror image. speed: [slowest, fastest] playback factor of training
    windows (log-uniform, slerp), or null. betas_spread: std of the normal each training window's
    SMPL betas are drawn from around its sequence's (its body shape and bone lengths; smpl72).
    rates: capture rates (fps), one drawn per training window, which is then the motion as
    captured at that rate and resampled to the store's, or null. observed_noise_deg: RMS angle of
    a random rotation on every joint of every observed frame of a training window;
    observed_noise_share: the share of training windows that get it."""

    store: str = ""
    train_split: str = "train"
    val_split: str = "test"  # "none": no validation (only last.pt is written)
    past_frames: int = 50
    future_frames: int = 25
    subsample: str = "none"
    weighting: str = "windows"
    time_reversal: bool = False
    use_actions: bool = False
    std_floor: float = 0.0
    canonical_yaw: bool = False
    mirror: float = 0.0
    speed: list[float] | None = None
    betas_spread: float = 0.0
    rates: list[float] | None = None
    observed_noise_deg: float = 0.0
    observed_noise_share: float = 1.0


@dataclass
class OptimConfig:
    optimizer: str = "adam"  # adam | adamw | sgd
    lr: float = 1e-3
    weight_decay: float = 0.0
    betas: list[float] = field(default_factory=lambda: [0.9, 0.999])
    momentum: float = 0.0  # sgd only
    clip_grad_norm: float | None = None
    batch_size: int = 16
    iterations: int = 1000
    # A wall-clock budget: training stops when it is spent and the schedule (its milestones and
    # decay in steps of ``iterations``) is laid over the budget instead of the step count.
    minutes: float | None = None


@dataclass
class ScheduleConfig:
    """kind: constant | constant_then_linear (thesis Table 4: constant for ``constant_steps``, then
    linear to 0 at the last iteration) | step (Martinez: x ``gamma`` every ``step_every``) |
    piecewise (lr x ``factors[i]`` from ``milestones[i]`` on; siMLPe: 3e-4 then 1e-5 after 30k)."""

    kind: str = "constant"
    constant_steps: int = 0
    step_every: int = 10000
    gamma: float = 0.95
    milestones: list[int] = field(default_factory=list)
    factors: list[float] = field(default_factory=list)


@dataclass
class LossConfig:
    """zero_root_orientation: leave the root orientation out of the loss (thesis 4.4.2.1).
    zero_translation: leave the root translation columns (h36m99/cmu117) out too.
    ignore_constant_dims: leave out the columns the store marks constant.
    position_weight / position_velocity_weight: add the mean per-joint distance (metres) of the
    predicted joints, and of their frame-to-frame velocities, by forward kinematics of the
    representation's skeleton with the global rotation and translation zeroed
    (``shapecast.training.objective``); 0 leaves them out. The angle terms keep their weight 1.
    early_frames_power p: in those terms predicted frame k weighs k^-p (mean 1; 0: all alike)."""

    zero_root_orientation: bool = True
    zero_translation: bool = False
    ignore_constant_dims: bool = True
    position_weight: float = 0.0
    position_velocity_weight: float = 0.0
    early_frames_power: float = 0.0


@dataclass
class EvalConfig:
    """Validation every ``every`` steps on ``windows`` fixed windows of the val split, predicting
    ``future_frames``; Euler errors are reported at ``horizons_ms``."""

    every: int = 500
    windows: int = 256
    future_frames: int = 25
    seed: int = 1234567890
    batch_size: int = 256
    horizons_ms: list[int] = field(default_factory=lambda: [80, 160, 320, 400, 560, 1000])


@dataclass
class RunConfig:
    out_dir: str = "runs/default"
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda | cuda:N | mps
    num_threads: int = 0  # torch intra-op threads; 0 leaves torch's default
    log_every: int = 10
    progress: bool = True
    # Faster steps: bf16 autocast of the model's matmuls (weights, optimiser and the position terms
    # stay float32) and torch.compile of the loss; together they halve the siMLPe-size CPU step
    # (benchmarks/bench_models.py --step-variants). Compiling takes ~30 s before the first step.
    precision: str = "fp32"  # fp32 | bf16
    compile: bool = False


_SECTIONS = {
    "data": DataConfig,
    "optim": OptimConfig,
    "schedule": ScheduleConfig,
    "loss": LossConfig,
    "eval": EvalConfig,
    "run": RunConfig,
}


@dataclass
class TrainConfig:
    """model: {"name": registered model, <its settings>}; the other sections as above."""

    model: dict[str, Any] = field(default_factory=lambda: {"name": "dct_mlp"})
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str | Path | None = None) -> TrainConfig:
        if not isinstance(values, dict):
            raise InputError("config must be a mapping of sections", source)
        unknown = sorted(set(values) - {"model", *_SECTIONS})
        if unknown:
            raise InputError(f"unknown config section(s): {', '.join(unknown)}", source)
        model = dict(values.get("model") or {})
        if "name" not in model:
            raise InputError("config needs model.name", source)
        sections = {}
        for name, section_cls in _SECTIONS.items():
            given = values.get(name) or {}
            if not isinstance(given, dict):
                raise InputError(f"config section {name!r} must be a mapping", source)
            known = {f.name for f in fields(section_cls)}
            bad = sorted(set(given) - known)
            if bad:
                raise InputError(
                    f"unknown key(s) in {name}: {', '.join(bad)} (known: {', '.join(sorted(known))})", source
                )
            sections[name] = section_cls(**_coerce(section_cls, name, given, source))
        return cls(model=model, **sections)


def _coerce(section_cls: type, section: str, given: dict[str, Any], source) -> dict[str, Any]:
    """``given`` with the number types its fields declare; a value of another type -> InputError."""
    hints = get_type_hints(section_cls)
    out = dict(given)
    for key, value in given.items():
        hint = hints[key]
        # YAML 1.1 reads "1e-3" as a string; fields typed float take it as the number it is.
        if isinstance(value, str) and "float" in str(hint) and _looks_like_float(value):
            out[key] = value = float(value)
        if hint is int and isinstance(value, float) and value.is_integer():
            out[key] = value = int(value)  # --set optim.iterations=1e4
        if not _fits(hint, value):
            want = str(hint) if get_args(hint) else hint.__name__
            raise InputError(f"{section}.{key} must be {want}, got {value!r}", source)
    return out


def _fits(hint: Any, value: Any) -> bool:
    if get_origin(hint) is list:
        return isinstance(value, list) and all(_fits(get_args(hint)[0], v) for v in value)
    if get_args(hint):  # X | None
        return any(_fits(h, value) for h in get_args(hint))
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, hint)


def _parse_value(text: str) -> Any:
    # YAML gives numbers, booleans, null and lists their types: --set optim.lr=1e-4 is a float.
    value = yaml.safe_load(text)
    if isinstance(value, str) and _looks_like_float(value):
        return float(value)
    return value


def _looks_like_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def apply_overrides(values: dict[str, Any], overrides: list[str], source: str | Path | None = None) -> dict[str, Any]:
    """Apply ``section.key=value`` strings (values parsed as YAML) to a config mapping in place."""
    for item in overrides:
        key, sep, text = item.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) < 2 or not all(parts):
            raise InputError(f"--set expects section.key=value, got {item!r}", source)
        node = values
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(f"--set {key}: {part} is not a section", source)
        node[parts[-1]] = _parse_value(text)
    return values


def budget_run_overrides(
    store: str | Path, out_dir: str | Path, minutes: float | None, seed: int, threads: int | None
) -> list[str]:
    """The ``--set`` strings of a benchmark's training run: ``store``, a wall-clock budget of ``minutes``
    (None: the recipe's own), no validation split (the test windows never choose the checkpoint:
    ``last.pt`` is scored), ``threads`` (None: the recipe's), no progress bar."""
    return [
        f"data.store={store}",
        *([] if minutes is None else [f"optim.minutes={minutes}"]),
        "data.val_split=none",
        f"run.out_dir={out_dir}",
        f"run.seed={seed}",
        *([] if threads is None else [f"run.num_threads={threads}"]),
        "run.progress=false",
    ]


def load_config(path: str | Path, overrides: list[str] | None = None) -> TrainConfig:
    """Read a YAML training config, apply ``--set`` overrides, validate the keys."""
    path = Path(path)
    values = read_yaml(path, "training config") or {}
    apply_overrides(values, list(overrides or []), path)
    return TrainConfig.from_dict(values, path)


def config_to_yaml(config: TrainConfig | dict[str, Any]) -> str:
    data = config.to_dict() if is_dataclass(config) else config
    return yaml.safe_dump(data, sort_keys=False)
