"""``shapecast benchmark``: the thesis's comparison (its Tables 6-9 and Figures 39-40) regenerated
by one command: train (or load) every model of a suite, evaluate them all with the baselines under
one protocol, write one report.

A suite is a YAML file (see ``benchmarks/suite_cmu_smpl.yaml``)::

    name: title of the report
    data: store path                      # relative paths: from the current folder
    protocol: thesis1000                  # any protocol name
    horizons_ms: [80, 160, 320, 400, 560, 1000]   # optional, default: the protocol's
    out_dir: docs/results/cmu_smpl        # the report
    runs_dir: runs/benchmark              # one training run folder per model
    baselines: [zero_velocity, constant_velocity]
    renders: 1                            # sample renders per action
    train: {data: ..., optim: ..., ...}   # training settings shared by every model
    models:
      - label: martinez                   # the name in the tables (default: model.name)
        model: {name: martinez, ...}      # the model section of a training config
        train: {optim: {lr: 0.005}}       # per-model overrides of the shared settings
        checkpoint: path.pt               # optional: load this instead of training

Each model trains with ``shapecast.training.train`` into ``runs_dir/<label>`` and is evaluated
from its final checkpoint (``last.pt``): the trainer's ``best.pt`` is chosen on its validation
split, which for the bundled sample is the test split, so using it would select on test data.
An existing ``last.pt`` of the same resolved config is reused unless ``retrain``.
"""

from __future__ import annotations

import copy
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import torch
import yaml

from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text, read_yaml
from shapecast.forecast.checkpoint import load_checkpoint
from shapecast.forecast.predictor import load_predictor
from shapecast.tasks.evaluate import run_evaluation
from shapecast.training.config import TrainConfig
from shapecast.training.trainer import train

__all__ = ["load_suite", "run_suite"]

_SUITE_KEYS = {
    "name",
    "data",
    "protocol",
    "horizons_ms",
    "out_dir",
    "runs_dir",
    "baselines",
    "renders",
    "train",
    "models",
    "split",
    "batch_size",
}
_MODEL_KEYS = {"label", "model", "train", "checkpoint"}


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def load_suite(path: str | Path) -> dict[str, Any]:
    """Read and validate a suite YAML; returns it with defaults filled in."""
    path = Path(path)
    suite = read_yaml(path, "suite config") or {}
    if not isinstance(suite, dict):
        raise InputError("suite must be a mapping", path)
    unknown = sorted(set(suite) - _SUITE_KEYS)
    if unknown:
        raise InputError(f"unknown suite key(s): {', '.join(unknown)} (known: {', '.join(sorted(_SUITE_KEYS))})", path)
    for key in ("data", "protocol", "models"):
        if key not in suite:
            raise InputError(f"suite needs {key!r}", path)
    models = suite["models"]
    if not isinstance(models, list) or not models:
        raise InputError("suite 'models' must be a non-empty list", path)
    labels = []
    for m in models:
        if not isinstance(m, dict) or "model" not in m or "name" not in (m["model"] or {}):
            raise InputError("each suite model needs model: {name: ...}", path)
        bad = sorted(set(m) - _MODEL_KEYS)
        if bad:
            raise InputError(f"unknown model key(s): {', '.join(bad)} (known: {', '.join(sorted(_MODEL_KEYS))})", path)
        m.setdefault("label", m["model"]["name"])
        labels.append(m["label"])
    if len(set(labels)) != len(labels):
        raise InputError(f"model labels must be unique, got {labels}", path)
    suite.setdefault("name", path.stem)
    suite.setdefault("out_dir", f"results/{path.stem}")
    suite.setdefault("runs_dir", f"runs/{path.stem}")
    suite.setdefault("baselines", ["zero_velocity"])
    suite.setdefault("renders", 1)
    suite.setdefault("train", {})
    suite.setdefault("split", "test")
    suite.setdefault("batch_size", 256)
    return suite


def _train_or_load(entry: dict, suite: dict, retrain: bool, device: str) -> tuple[Path, dict]:
    """-> (checkpoint path, summary row)."""
    label = entry["label"]
    if entry.get("checkpoint"):
        ckpt = Path(entry["checkpoint"])
        if not ckpt.is_file():
            raise InputError(f"checkpoint of {label} not found", ckpt)
        return ckpt, {
            "label": label,
            "source": f"loaded {ckpt}",
            "steps": load_checkpoint(ckpt).get("step", ""),
            "train_s": 0.0,
        }
    values = _merge(suite["train"], entry.get("train") or {})
    values["model"] = copy.deepcopy(entry["model"])
    values.setdefault("data", {})["store"] = str(suite["data"])
    run = values.setdefault("run", {})
    run["out_dir"] = str(Path(suite["runs_dir"]) / label)
    run["device"] = device
    config = TrainConfig.from_dict(values, source=f"suite model {label}")
    last = Path(run["out_dir"]) / "last.pt"
    if last.is_file() and not retrain:
        ckpt = load_checkpoint(last)
        if int(ckpt.get("step", -1)) == config.optim.iterations and _same_config(
            ckpt.get("train_config", {}), config.to_dict()
        ):
            return last, {"label": label, "source": f"reused {last}", "steps": ckpt["step"], "train_s": 0.0}
    started = time.perf_counter()
    result = train(config)
    return last, {
        "label": label,
        "source": f"trained into {run['out_dir']}",
        "steps": result.step,
        "train_s": time.perf_counter() - started,
    }


def _same_config(saved: dict, wanted: dict) -> bool:
    """Whether a saved resolved config is the run ``wanted`` asks for (the model section is resolved
    by the trainer, so only its name and the given settings are compared)."""
    for section, values in wanted.items():
        if section == "model":
            if any(saved.get("model", {}).get(k) != v for k, v in values.items()):
                return False
        elif section != "run" and saved.get(section) != values:
            return False
    return True


def run_suite(
    config_path: str | Path, out_dir: str | Path | None = None, retrain: bool = False, device: str = "cpu"
) -> Path:
    """Train/load every suite model, evaluate all with the baselines, write the report. Returns report.md."""
    suite = load_suite(config_path)
    out = Path(out_dir or suite["out_dir"])
    started = time.perf_counter()
    rows, predictors = [], []
    for entry in suite["models"]:
        ckpt, row = _train_or_load(entry, suite, retrain, device)
        p = load_predictor(ckpt, device)
        p.name = entry["label"]
        row["params"] = sum(x.numel() for x in p.model.parameters())
        row["checkpoint"] = str(ckpt)
        rows.append(row)
        predictors.append(p)
    train_s = time.perf_counter() - started

    command = (
        "shapecast benchmark --config "
        + shlex.quote(str(config_path))
        + (f" -o {shlex.quote(str(out_dir))}" if out_dir else "")
    )
    table = ["| model | parameters | training steps | training time (s) | source |", "|---|---|---|---|---|"]
    table += [f"| {r['label']} | {r['params']:,} | {r['steps']} | {r['train_s']:.0f} | {r['source']} |" for r in rows]
    machine = f"{os.cpu_count()}-core {platform.machine()} CPU" + (
        f", {torch.cuda.get_device_name()}" if torch.cuda.is_available() else ", no GPU"
    )
    intro = (
        f"Regenerate with `{command}` (from the repository root). Trained and evaluated on a {machine}, device "
        f"`{device}`; training took {train_s / 60:.1f} min in all.\n\nData: `{suite['data']}`, split "
        f"`{suite['split']}`; protocol `{suite['protocol']}`. Training settings of every model are in "
        f"`{Path(config_path).as_posix()}` and each run's `config.yaml`; models are scored from their final "
        "checkpoint.\n\n" + "\n".join(table) + "\n"
    )
    run = run_evaluation(
        suite["data"],
        [],
        list(suite["baselines"]),
        suite["protocol"],
        out,
        split=suite["split"],
        horizons_ms=tuple(suite["horizons_ms"]) if suite.get("horizons_ms") else None,
        renders=int(suite["renders"]),
        device=device,
        batch_size=int(suite["batch_size"]),
        predictors=predictors,
        title=suite["name"],
        intro=intro,
    )
    total_s = time.perf_counter() - started
    resolved = {
        "suite": suite,
        "command": command,
        "argv": sys.argv,
        "models": rows,
        "train_s": round(train_s, 1),
        "total_s": round(total_s, 1),
    }
    atomic_write_text(out / "suite.yaml", yaml.safe_dump(resolved, sort_keys=False, default_flow_style=None))
    return run.paths["md"]
