"""``shapecast demo``: the main job on the bundled sample, in a few minutes on a laptop CPU.

Forecasts the bundled CMU-SMPL test sequences with the pretrained checkpoints, prints their error
table beside zero-velocity and writes a GIF (ground truth beside the predictions) into the output
folder, with the full report (Markdown, CSV, JSON, curves) next to it.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import typer
from rich.console import Console

_out = Console()


def register(app: typer.Typer) -> None:
    @app.command("demo")
    def demo(
        out: Path = typer.Option(Path("demo"), "--out", "-o", help="Output folder."),
        # Every 50 + 25-frame window at stride 5: the bundled test clips are short (walking 75-104
        # frames), so the thesis's 50 + 50 windows would see a single walking clip.
        protocol: str = typer.Option("all", "--protocol", "-p", help="Evaluation protocol on the bundled test split."),
        device: str = typer.Option("cpu", "--device", help="cpu, cuda, ..."),
    ) -> None:
        """Forecast the bundled test sequences with the pretrained models, print errors, write a GIF."""
        from shapecast.cli.evaluate import print_summary
        from shapecast.evaluation.run import run_evaluation
        from shapecast.sample_data import CMU_SMPL
        from shapecast.training.predictor import BUNDLED, bundled_checkpoint

        started = time.perf_counter()
        checkpoints = [bundled_checkpoint(name) for name in BUNDLED]
        _out.print(f"data: {CMU_SMPL.name} (CMU motion capture retargeted to SMPL), models: {', '.join(BUNDLED)} + zero_velocity")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run = run_evaluation(
                CMU_SMPL, checkpoints, ["zero_velocity"], protocol, out, renders=1, device=device,
                title=f"shapecast demo: {protocol} on the bundled CMU-SMPL test split",
            )  # fmt: skip
        for w in caught:
            _out.print(f"[yellow]warning:[/] {w.message}", highlight=False)
        print_summary(run, "euler")
        print_summary(run, "mpjpe_mm")
        gifs = sorted(Path(out).rglob("*.gif"))
        _out.print(f"report: {run.paths['md']}")
        for g in gifs:
            _out.print(f"animation: {g}")
        _out.print(f"done in {time.perf_counter() - started:.0f} s")
