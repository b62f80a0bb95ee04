"""``shapecast prepare``: compile the live path's kernels once, so no start pays for it."""

from __future__ import annotations

import typer
from rich.console import Console


def register(app: typer.Typer) -> None:
    @app.command(
        "prepare",
        help="Compile the numba kernels of `shapecast live` into numba's cache (once per machine and version, "
        "~30 s on a 2-core CPU; `make` runs it at set-up): without it a machine's first live start spends that "
        "time before its first frame.",
    )
    def prepare() -> None:
        from shapecast.tasks.live import compile_kernels

        console = Console(stderr=True)
        with console.status("compiling the live kernels (numba)"):
            seconds = compile_kernels()
        console.print(f"live kernels compiled and cached in {seconds:.1f} s", highlight=False)
