"""``shapecast live``: a live source in (video file played in real time, camera, stream URL), the
person's body and its forecast frame by frame out."""

from __future__ import annotations

from pathlib import Path

import typer

from shapecast.cli._options import BundledCheckpoint, ForecastSeconds, MaxHeight, PanelBody


def register(app: typer.Typer) -> None:
    @app.command(
        "live",
        help="Forecast the person's motion while they move: MediaPipe landmarks -> causal SMPL fit -> "
        "streaming forecast, on every frame the CPU keeps up with.",
    )
    def live(
        source: str = typer.Argument(
            ...,
            help="A video file (played at its own frame rate, as a camera), a camera (/dev/video0 or 0), "
            "or a URL ffmpeg reads.",
        ),
        output: Path = typer.Option(
            ...,
            "--output",
            "-o",
            help="Output .mp4 (input | body + forecast ghost); <stem>.npz of every processed frame beside it.",
        ),
        seconds: ForecastSeconds = 1.0,
        checkpoint: BundledCheckpoint = None,
        body: PanelBody = "skeleton",
        mirror_view: bool = typer.Option(
            False,
            "--mirror-view/--no-mirror-view",
            help="Also run MediaPipe on the mirrored frame (a second thread): fewer front/back mistakes, "
            "twice the detector's work.",
        ),
        steps: int = typer.Option(
            None, "--steps", help="Optimiser steps of the causal fit per frame (default: CausalFitConfig's, 20)."
        ),
        detect_ahead: bool = typer.Option(
            True,
            "--detect-ahead/--no-detect-ahead",
            help="Find the next frame's landmarks on a thread while this one is fitted: more frames/s where a core is "
            "free (with --mirror-view it adds latency).",
        ),
        max_height: MaxHeight = 480,
        stall_timeout: float = typer.Option(
            5.0, "--stall-timeout", help="End when the source sends no frame for this many seconds."
        ),
        max_seconds: float = typer.Option(
            None,
            "--max-seconds",
            help="Stop after this many seconds of the source (default: its end, a stall or Ctrl-C).",
        ),
    ) -> None:
        from contextlib import nullcontext

        import numpy as np
        from rich.console import Console

        from shapecast.errors import InputError
        from shapecast.progress import progress_bar
        from shapecast.tasks.live import LiveConfig, run_live
        from shapecast.video.causal_fit import CausalFitConfig

        if steps is not None and steps < 1:
            raise InputError(f"--steps must be >= 1, got {steps}")
        cfg = LiveConfig(
            seconds=seconds,
            checkpoint=None if checkpoint is None else str(checkpoint),
            body=body,
            mirror_view=mirror_view,
            max_height=max_height,
            stall_timeout_s=stall_timeout,
            max_seconds=max_seconds,
            detect_ahead=detect_ahead,
            fit=CausalFitConfig() if steps is None else CausalFitConfig(steps=steps),
        )
        console = Console(stderr=True)
        with (
            progress_bar("{task.description:<22}", console=console)
            if console.is_terminal
            else nullcontext() as progress
        ):
            # Until the first frame: the model, MediaPipe and the compiled kernels load, each named as it starts.
            task = progress.add_task("starting", total=None) if progress is not None else None

            # On a terminal only: piped, stderr keeps its one summary (or error) line.
            def on_status(text: str) -> None:
                if progress is not None:
                    progress.update(task, description=text)

            def on_frame(processed: int, dropped: int) -> None:
                if progress is not None:
                    progress.update(task, completed=processed, description=f"live ({dropped} dropped)")

            result = run_live(source, output, cfg, on_frame=on_frame, on_status=on_status)
        for note in result.notes:
            console.print(f"[yellow]note:[/] {note}", highlight=False)
        lat = result.latency_ms
        console.print(
            f"{result.end_reason}: {result.processed} frames processed, {result.dropped} dropped, "
            f"{result.frames_per_s:.1f} frames/s, "
            f"latency median {float(np.median(lat)):.0f} ms, p95 {float(np.percentile(lat, 95)):.0f} ms",
            highlight=False,
            soft_wrap=True,
        )
        console.print(f"wrote {output} and {output.with_suffix('.npz')}", highlight=False, soft_wrap=True)
