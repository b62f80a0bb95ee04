"""What every command prints the same way: one warning line."""

from __future__ import annotations

from rich.console import Console

__all__ = ["warn"]

_out = Console()


def warn(message: object, console: Console | None = None) -> None:
    """``warning: message`` on ``console`` (default: stdout), one line, not wrapped to the terminal."""
    (console or _out).print(f"[yellow]warning:[/] {message}", highlight=False, soft_wrap=True)
