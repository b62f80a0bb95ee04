"""``shapecast build-video-sample``: the bundled video sample (SMPL fitted to real videos, split test)."""

from __future__ import annotations

from pathlib import Path

import typer

from shapecast.cli._options import BundledStore, Quiet, StoreFps
from shapecast.sample_data import VIDEO_SMPL


def build_video_sample_command(
    videos: Path = typer.Option(
        ...,
        "--videos",
        help="Folder of the videos (*.mp4, *.mov, ...); a LICENSE* file beside them is stored with the motion.",
    ),
    output: BundledStore = VIDEO_SMPL,
    fps: StoreFps = 25.0,
    quiet: Quiet = False,
) -> None:
    """Fit SMPL to every video of a folder and pack the longest fitted segment of each as a test-split store."""
    from shapecast.tasks.video.sample import build_video_sample, list_videos

    summary = build_video_sample(list_videos(videos), output, fps=fps, progress=not quiet)
    clips = ", ".join(
        f"{name} {n} frames (from {summary['source_fps'][name]:g} fps, fit {summary['seconds'][name]:.0f} s)"
        for name, n in summary["frames"].items()
    )
    print(f"wrote {output}: {summary['sequences']} sequences at {fps:g} fps: {clips}")


def register(app: typer.Typer) -> None:
    app.command(
        "build-video-sample", help="Build the bundled video sample: SMPL fitted to real videos (make sample-data)."
    )(build_video_sample_command)
