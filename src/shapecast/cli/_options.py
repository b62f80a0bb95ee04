"""Options that several commands take, defined once: ``name: Type = default`` in a command's
signature (the default stays with the command, where it differs)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = [
    "MotionFile",
    "Compare",
    "Body",
    "SmplModel",
    "Observed",
    "Sequence",
    "ForecastSeconds",
    "BundledCheckpoint",
    "PanelBody",
    "MaxHeight",
    "BundledStore",
    "StoreFps",
    "Quiet",
]

# A motion shown with predictions of it (render, view).
MotionFile = Annotated[
    Path,
    typer.Argument(help="Ground-truth motion: any file shapecast reads (AMASS/shapecast .npz, H3.6M/CMU text, ...)."),
]
Compare = Annotated[
    list[str] | None,
    typer.Option("--compare", "-c", help="A prediction to show beside it: PATH or NAME=PATH (repeatable)."),
]
Body = Annotated[
    str, typer.Option("--body", "-b", help="mannequin (free, default), smpl (needs model files) or skeleton.")
]
SmplModel = Annotated[
    Path | None, typer.Option("--smpl-model", help="SMPL model file or folder (default: $SHAPECAST_SMPL_DIR).")
]
Observed = Annotated[
    int | None, typer.Option("--observed", help="Frames of observed input (default: the file's predicted_from).")
]
Sequence = Annotated[str | None, typer.Option("--sequence", help="Sequence name, for files that hold several.")]

# A person's body fitted from video and forecast (video, live).
ForecastSeconds = Annotated[float, typer.Option("--seconds", "-s", help="Forecast horizon in seconds.")]
BundledCheckpoint = Annotated[
    Path | None,
    typer.Option(
        "--checkpoint", "-c", help="Trained checkpoint, or a bundled one by name: dct_mlp (the default), martinez."
    ),
]
PanelBody = Annotated[
    str, typer.Option("--body", help="Right panel: skeleton (fast) or mannequin (shaded mesh, slower).")
]
MaxHeight = Annotated[int, typer.Option("--max-height", help="Output video height cap in pixels.")]

# A store built from source data (build-sample, build-video-sample, pack).
BundledStore = Annotated[Path, typer.Option("-o", "--output", help="Store to write (default: the bundled one).")]
StoreFps = Annotated[float, typer.Option("--fps", help="Frame rate of the store.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
