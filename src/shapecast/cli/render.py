"""``shapecast render``: a motion (and predictions of it) as a GIF, an MP4 or a thesis-style strip."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from shapecast.cli._options import Body, Compare, MotionFile, Observed, Sequence, SmplModel

_out = Console()


def _named(spec: str) -> tuple[str, Path]:
    """``NAME=path`` or ``path`` (named after the file)."""
    name, sep, path = spec.partition("=")
    if sep and name and not Path(spec).exists():
        return name, Path(path)
    return Path(spec).stem, Path(spec)


def _frames(spec: str | None) -> slice | None:
    if spec is None:
        return None
    from shapecast.errors import InputError

    try:
        parts = [int(p) if p else None for p in spec.split(":")]
    except ValueError:
        raise InputError(f"--frames wants START:STOP (e.g. 0:100), got {spec!r}") from None
    if len(parts) != 2:
        raise InputError(f"--frames wants START:STOP (e.g. 0:100), got {spec!r}")
    return slice(*parts)


def _read(path: Path, sequence: str | None = None):
    """The motion in ``path`` (a mocap rig retargeted on the way), with ``path`` as its source, so
    that the renderer's errors name the file given here, not the one it was converted from."""
    from shapecast.cli._console import read_motion_file

    return read_motion_file(path, sequence, _out).replace(source=str(path))


def _compared(compare: list[str] | None) -> dict:
    """``--compare`` PATH or NAME=PATH, repeated -> {name: motion}; two of one name are refused."""
    from shapecast.errors import InputError

    predictions = {}
    for spec in compare or []:
        name, path = _named(spec)
        if name in predictions:
            raise InputError(f"two predictions are named {name!r}; use NAME=PATH", path)
        predictions[name] = _read(path)
    return predictions


def register(app: typer.Typer) -> None:
    @app.command("render")
    def render(
        motion: MotionFile,
        output: Path = typer.Option(
            ..., "--output", "-o", help="Output: .gif or .mp4 (animation), .png (frame strip)."
        ),
        compare: Compare = None,
        body: Body = "mannequin",
        smpl_model: SmplModel = None,
        layout: str = typer.Option("side", "--layout", help="side (one panel each) or overlay (one panel)."),
        size: int = typer.Option(None, "--size", help="Panel height in pixels (default 512; 256 for strips)."),
        fps: float = typer.Option(None, "--fps", help="Output frame rate (frames are skipped to reach it)."),
        frames: str = typer.Option(
            None,
            "--frames",
            help="Only frames START:STOP of the ground truth (default for a forecast: its last observed "
            "second, then the forecast; ':' for every frame).",
        ),
        observed: Observed = None,
        sequence: Sequence = None,
        antialias: int = typer.Option(
            None,
            "--antialias",
            help="Draw N times larger and average down: 1 (off, default for animations), 2 (default for strips), 3, 4.",
        ),
        samples: bool = typer.Option(
            False,
            "--samples",
            help="MOTION is a file of shapecast predict --samples K: draw its K futures as translucent "
            "bodies fanning out from the observed motion (one panel; a .png is a strip of them).",
        ),
    ) -> None:
        """Render MOTION (with --compare predictions beside it): ground truth, predictions and
        observed frames in their own colours, labelled with frame, time and status."""
        from shapecast.errors import InputError
        from shapecast.rendering import RenderOptions, render_motion, render_samples

        if samples:
            from shapecast.data.forecast_samples import read_forecast_samples

            if compare:
                raise InputError("--samples draws one file's futures; it takes no --compare", motion)
            _, futures = read_forecast_samples(motion)
            options = RenderOptions(
                size=size,
                fps=fps,
                frames=_frames(frames),
                body=body,
                smpl_model=smpl_model,
                observed_frames=observed,
                antialias=antialias,
            )
            _out.print(f"wrote {render_samples(futures, output, options)}")
            return
        gt = _read(motion, sequence)
        predictions = _compared(compare)
        if frames is None:
            from shapecast.rendering.timeline import forecast_frames

            shown = forecast_frames(observed if observed is not None else gt.predicted_from, gt.fps)
        else:
            shown = _frames(frames)
        options = RenderOptions(
            size=size,
            fps=fps,
            frames=shown,
            body=body,
            smpl_model=smpl_model,
            layout=layout,
            observed_frames=observed,
            antialias=antialias,
        )
        result = render_motion(gt, predictions, output, options)
        _out.print(f"wrote {result}")
