"""``shapecast video``: an RGB video in, the person's fitted SMPL motion and its forecast out."""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path

import typer

from shapecast.cli._options import BundledCheckpoint, ForecastSeconds, MaxHeight, PanelBody


def register(app: typer.Typer) -> None:
    @app.command("video")
    def video(
        input: Path = typer.Argument(..., help="Input video (.mp4, .mov, ... anything ffmpeg reads) of a person."),
        output: Path = typer.Option(
            ...,
            "--output",
            "-o",
            help="Output .mp4 (input | fitted body, then forecast); <stem>.npz is written beside it.",
        ),
        seconds: ForecastSeconds = 1.0,
        checkpoint: BundledCheckpoint = None,
        sliding: bool = typer.Option(
            False,
            "--sliding",
            help="Also forecast from every frame (shown over the fitted body; saved as sliding_pred_poses).",
        ),
        body: PanelBody = "skeleton",
        mirror_view: bool = typer.Option(
            True,
            "--mirror-view/--no-mirror-view",
            help="Also run MediaPipe on the mirrored frames and combine both readings: more accurate "
            "(closed loop 46 vs 56 mm); on 2 free cores no extra time, on a busy machine twice the landmark stage's.",
        ),
        iterations: int = typer.Option(120, "--iterations", help="Optimiser steps of the SMPL fit."),
        max_height: MaxHeight = 720,
        device: str = typer.Option("cpu", "--device", help="Device of the fit: cpu, cuda, ..."),
    ) -> None:
        """Fit SMPL (pose + shape) to the person in a video with MediaPipe landmarks, forecast the next seconds."""
        from rich.console import Console

        from shapecast.errors import InputError
        from shapecast.progress import progress_bar
        from shapecast.tasks.video import VideoConfig, run_video
        from shapecast.video.fit import FitConfig

        if output.suffix.lower() != ".mp4":
            raise InputError("output must be an .mp4 file", output)
        if iterations < 1:
            raise InputError(f"--iterations must be >= 1, got {iterations}")
        cfg = VideoConfig(
            seconds=seconds,
            checkpoint=None if checkpoint is None else str(checkpoint),
            sliding=sliding,
            body=body,
            mirror_view=mirror_view,
            max_height=max_height,
            fit=FitConfig(iterations=iterations, device=device),
        )
        console = Console(stderr=True)
        # Bars on a terminal; logs and pipes get the summary lines only (an error stays one line).
        with (
            progress_bar("{task.description:<22}", console=console)
            if console.is_terminal
            else nullcontext() as progress
        ):
            result = run_video(input, output, cfg, progress=progress)
        for note in result.notes:
            console.print(f"[yellow]note:[/] {note}", highlight=False)
        t = result.motion.num_frames
        console.print(
            f"{input.name}: {t} frames, person detected in {int(result.detected.sum())}, body fitted on "
            f"{int(result.fitted.sum())} ({100 * result.fitted.mean():.1f}%); "
            f"forecast {len(result.pred_poses)} frames at "
            f"{result.forecast.fps:g} fps with {result.predictor}; total {sum(result.timings_s.values()):.1f} s",
            highlight=False,
        )
        console.print("stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in result.timings_s.items()), highlight=False)
        console.print(f"wrote {output} and {output.with_suffix('.npz')}", highlight=False)
