"""The one progress bar of every long command (rich, on stderr)."""

from __future__ import annotations

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

__all__ = ["progress_bar"]


def progress_bar(label: str = "{task.description}", enabled: bool = True, console=None) -> Progress:
    """label, count done / total, time spent and left; ``enabled=False``: silent."""
    return Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        disable=not enabled,
        console=console,
    )
