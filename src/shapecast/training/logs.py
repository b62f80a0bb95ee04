"""Run logs: CSV files rewritten atomically with each checkpoint (so they always match
``last.pt``), TensorBoard scalars, a PNG of the curves, and the rich progress bar of a run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from shapecast.fileio import atomic_write_text, save_figure

__all__ = ["RunLogs", "TrainProgress", "plot_curves"]


class RunLogs:
    """CSV rows kept in memory and rewritten atomically with each checkpoint, plus TensorBoard."""

    def __init__(self, out_dir: Path, start_step: int, enabled: bool, reference: dict[str, float] | None = None):
        self.out_dir, self.enabled = out_dir, enabled
        self.reference = reference or {}  # zero-velocity errors on the validation windows
        self.rows: dict[str, list[dict[str, Any]]] = {"train": [], "val": []}
        self.writer = None
        if not enabled:
            return
        for split in self.rows:
            path = out_dir / f"{split}.csv"
            if start_step and path.exists():
                self.rows[split] = [r for r in _read_csv(path) if r["step"] <= start_step]
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(out_dir / "tensorboard"), purge_step=start_step + 1 if start_step else None)

    def add(self, split: str, step: int, values: dict[str, float]) -> None:
        if not self.enabled:
            return
        self.rows[split].append({"step": step, **values})
        for k, v in values.items():
            self.writer.add_scalar(f"{split}/{k}", v, step)

    def flush(self) -> None:
        if not self.enabled:
            return
        for split, rows in self.rows.items():
            if rows:
                columns = list(dict.fromkeys(k for r in rows for k in r))
                lines = [",".join(columns)] + [",".join(_fmt(r.get(c, "")) for c in columns) for r in rows]
                atomic_write_text(self.out_dir / f"{split}.csv", "\n".join(lines) + "\n")
        if self.rows["train"]:
            plot_curves(self.out_dir / "curves.png", self.rows["train"], self.rows["val"], self.reference)
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.flush()
            self.writer.close()


def plot_curves(
    path: Path, train: list[dict[str, Any]], val: list[dict[str, Any]], reference: dict[str, float]
) -> None:
    """Training loss and lr (left), validation Euler error per horizon with the zero-velocity
    level dashed (right), written atomically to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_loss, ax_val) = plt.subplots(1, 2, figsize=(11, 4))
    steps = [r["step"] for r in train]
    ax_loss.plot(steps, [r["loss"] for r in train], lw=1, label="train loss")
    ax_loss.set(xlabel="step", ylabel="loss", yscale="log", title="training")
    ax_lr = ax_loss.twinx()
    ax_lr.plot(steps, [r["lr"] for r in train], color="grey", lw=1, ls=":", label="lr")
    ax_lr.set_ylabel("lr")
    keys = [k for k in (val[0] if val else {}) if k.startswith("euler_") and k.endswith("ms")]
    for i, key in enumerate(keys):
        colour = f"C{i}"
        ax_val.plot([r["step"] for r in val], [r[key] for r in val], "o-", color=colour, ms=3, label=key[6:])
        if key in reference:
            ax_val.axhline(reference[key], color=colour, ls="--", lw=0.8)
    ax_val.set(xlabel="step", ylabel="Euler error (rad)", title="validation (dashed: zero-velocity)")
    if keys:
        ax_val.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _read_csv(path: Path) -> list[dict[str, Any]]:
    lines = path.read_text().splitlines()
    if not lines:
        return []
    header = lines[0].split(",")
    rows = []
    for line in lines[1:]:
        values = line.split(",")
        rows.append({k: int(v) if k == "step" else (float(v) if v != "" else v) for k, v in zip(header, values)})
    return rows


class TrainProgress:
    """A rich progress bar with loss, lr, it/s and ETA (or nothing when disabled). Without a
    terminal (output to a log file) the bar cannot redraw: a plain line every 5% instead."""

    def __init__(self, enabled: bool, total: int, start: int):
        self.enabled = enabled
        self.total = total
        self.every = max(total // 20, 1)
        if not enabled:
            return
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("[bold]train"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("loss {task.fields[loss]}  lr {task.fields[lr]}  {task.fields[speed]} it/s"),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
        )
        self.progress.start()
        self.task = self.progress.add_task("train", total=total, completed=start, loss="-", lr="-", speed="-")

    def update(self, step: int, loss: float | None = None, lr: float | None = None, speed: float | None = None) -> None:
        if not self.enabled:
            return
        extra = {}
        if loss is not None:
            extra = {"loss": f"{loss:.4f}", "lr": f"{lr:.2e}", "speed": f"{speed:.1f}"}
        self.progress.update(self.task, completed=step, **extra)
        if not self.progress.console.is_terminal and step % self.every == 0:
            f = self.progress.tasks[0].fields
            eta = self.progress.tasks[0].time_remaining
            eta_text = "?" if eta is None else f"{eta / 60:.1f} min"
            self.log(f"step {step}/{self.total}: loss {f['loss']}  lr {f['lr']}  {f['speed']} it/s  eta {eta_text}")

    def log(self, text: str) -> None:
        if self.enabled:
            self.progress.console.print(text, highlight=False)

    def close(self) -> None:
        if self.enabled:
            self.progress.stop()
