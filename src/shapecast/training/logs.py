"""Run logs: CSV files rewritten atomically with each checkpoint (so they always match
``last.pt``), TensorBoard scalars, and the rich progress bar of a training run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from shapecast.fileio import atomic_write_text

__all__ = ["RunLogs", "TrainProgress"]


class RunLogs:
    """CSV rows kept in memory and rewritten atomically with each checkpoint, plus TensorBoard."""

    def __init__(self, out_dir: Path, start_step: int, enabled: bool):
        self.out_dir, self.enabled = out_dir, enabled
        self.rows: dict[str, list[dict[str, Any]]] = {"train": [], "val": []}
        self.writer = None
        if not enabled:
            return
        for split in self.rows:
            path = out_dir / f"{split}.csv"
            if start_step and path.exists():
                self.rows[split] = [r for r in _read_csv(path) if int(r["step"]) <= start_step]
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
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.flush()
            self.writer.close()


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
        rows.append({k: (float(v) if k != "step" and v != "" else v) for k, v in zip(header, values)})
    return rows


class TrainProgress:
    """A rich progress bar with loss, lr, it/s and ETA (or nothing when disabled)."""

    def __init__(self, enabled: bool, total: int, start: int):
        self.enabled = enabled
        if not enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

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

    def log(self, text: str) -> None:
        if self.enabled:
            self.progress.console.print(text, highlight=False)

    def close(self) -> None:
        if self.enabled:
            self.progress.stop()
