"""``shapecast train``: train any registered model from a YAML config (also under torchrun)."""

from __future__ import annotations

import warnings
from pathlib import Path

import typer
from rich.console import Console

from shapecast.cli._console import warn

_out = Console()


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train(
        config: Path = typer.Option(..., "--config", "-c", help="Training config YAML (see configs/)."),
        overrides: list[str] = typer.Option(
            [], "--set", help="Override one setting: section.key=value (repeatable), e.g. optim.lr=1e-4."
        ),
        resume: bool = typer.Option(False, "--resume", help="Continue exactly from run.out_dir/last.pt."),
        minutes: float | None = typer.Option(
            None,
            "--minutes",
            help="Wall-clock budget: stop after M minutes, the lr schedule laid over them (optim.minutes).",
        ),
    ) -> None:
        """Train a model; writes best.pt, last.pt, config.yaml, train/val CSV and TensorBoard logs to run.out_dir.

        Multi-GPU / multi-node: torchrun --nproc_per_node N -m shapecast train --config ...
        """
        from shapecast.errors import InputError
        from shapecast.training.config import load_config
        from shapecast.training.trainer import train as run_training

        if not config.is_file():
            raise FileNotFoundError(2, "file not found", str(config))
        cfg = load_config(config, overrides + ([f"optim.minutes={minutes}"] if minutes is not None else []))
        with warnings.catch_warnings():
            # Data warnings (short sequences skipped, ...) as one line each, not with source lines.
            warnings.showwarning = lambda message, *_: warn(message, _out)
            try:
                result = run_training(cfg, resume=resume)
            except InputError as e:
                if e.path is not None:
                    raise
                # A problem of no particular file (unknown model, schedule, ...) is the config's.
                raise InputError(e.problem, config) from None
        if result.out_dir is not None and _is_rank0():
            # Joint-position stores validate by MPJPE (their "euler_mean" is only the selection key).
            prefix, title = (
                ("mpjpe_mm_", "val MPJPE (mm):") if "mpjpe_mm_mean" in result.val else ("euler_", "val Euler error:")
            )
            val = "  ".join(f"{k}={v:.4f}" for k, v in result.val.items() if k.startswith(prefix))
            zv = "  ".join(f"{k}={v:.4f}" for k, v in result.zero_velocity.items() if k.startswith(prefix))
            _out.print(
                f"{'interrupted' if result.interrupted else 'done'} at step {result.step} in {result.wall_s:.1f} s; "
                f"checkpoints in {result.out_dir}"
            )
            if val:
                _out.print(f"{title:<18} {val}")
            if zv:
                _out.print(f"zero-velocity:     {zv}")


def _is_rank0() -> bool:
    import os

    return os.environ.get("RANK", "0") == "0"
