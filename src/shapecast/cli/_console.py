"""What every command prints the same way: one warning line; a motion file read for a command."""

from __future__ import annotations

from rich.console import Console

__all__ = ["warn", "read_motion_file"]

_out = Console()


def warn(message: object, console: Console | None = None) -> None:
    """``warning: message`` on ``console`` (default: stdout), one line, not wrapped to the terminal."""
    (console or _out).print(f"[yellow]warning:[/] {message}", highlight=False, soft_wrap=True)


def read_motion_file(path, sequence: str | None = None, console: Console | None = None):
    """The motion in ``path`` for a command that shows or forecasts it: any format shapecast reads,
    a mocap rig retargeted to SMPL on the way (``retarget.load``): its reader's warnings and its
    one-line quality summary printed."""
    import warnings

    from shapecast.retarget.load import load_motion

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion, summary = load_motion(path, sequence)
    for w in dict.fromkeys(str(w.message) for w in caught):
        warn(w, console)
    if summary is not None:
        (console or _out).print(summary, highlight=False, soft_wrap=True)
    return motion
