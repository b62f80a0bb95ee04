"""``shapecast predict``: forecast the frames that follow a motion file."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from shapecast.cli._console import warn

_out = Console()


def register(app: typer.Typer) -> None:
    @app.command("predict")
    def predict(
        input: Path = typer.Option(..., "--input", "-i", help="Observed motion: any file shapecast reads (AMASS .npz, H3.6M/CMU text, ...)."),
        output: Path = typer.Option(..., "--output", "-o", help="Output .npz: the input motion with the predicted frames appended."),
        checkpoint: Path = typer.Option(None, "--checkpoint", "-c", help="Trained checkpoint (default: the bundled dct_mlp)."),
        model: str = typer.Option(None, "--model", "-m", help="Use a baseline instead (zero_velocity, constant_velocity)."),
        frames: int = typer.Option(25, "--frames", "-n", help="Frames to predict."),
        action: str = typer.Option(None, "--action", help="Action label, for models trained with action one-hots (default: the motion's own; none: the no-action input, with a warning)."),
        sequence: str = typer.Option(None, "--sequence", help="Sequence name, for files that hold several (stores, thesis HDF5)."),
        render: Path = typer.Option(None, "--render", help="Also render the result (.gif / .mp4 / .png)."),
        device: str = typer.Option("cpu", "--device", help="cpu, cuda, cuda:1, mps or auto."),
        range_check: bool = typer.Option(True, "--range-check/--no-range-check",
                                         help="Score the observed SMPL poses with the bundled pose prior; out of range, blend the "
                                              "checkpoint's forecast towards zero-velocity (baselines are not checked)."),
    ) -> None:
        """Predict FRAMES frames after the end of the input and save observed + predicted frames."""
        import warnings

        from shapecast.data.formats import read_any
        from shapecast.errors import InputError
        from shapecast.training.predictor import Predictor

        if checkpoint is not None and model is not None:
            raise InputError("give --checkpoint or --model, not both")
        if output.resolve() == input.resolve():
            raise InputError("the output would overwrite the input motion; choose another --output", output)
        if render is not None:
            from shapecast.rendering.output import check_output_path

            check_output_path(render)  # before anything is written
        motion = read_any(input, sequence=sequence)
        if motion.representation is None:
            raise InputError(f"{type(motion).__name__} of a mocap rig, not motion a model reads (retarget it first: shapecast convert)", input)
        if model is not None:
            predictor = Predictor.from_model(model, representation=motion.representation, fps=motion.fps, device=device)
        else:
            predictor = Predictor.load(checkpoint, device=device, range_check=range_check)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = predictor.predict(motion, frames=frames, action=action)
            except InputError as e:  # name the file given, not the one the motion was converted from
                if e.path is None or e.path != motion.source:
                    raise
                raise InputError(e.problem, input) from None
        note = predictor.last_range_check.note() if predictor.last_range_check is not None else ""
        for w in caught:
            if str(w.message) != note:
                warn(w.message, _out)
        result.save(output)
        _out.print(f"{predictor.model_name}: {result.predicted_from} observed + {frames} predicted frames at {result.fps:g} fps -> {output}")
        if note:
            _out.print(f"[yellow]note:[/] {note}", highlight=False)
        if render is not None:
            from shapecast.rendering import render_motion

            # One body, observed + predicted: the renderer marks the frames after predicted_from.
            render_motion(result, None, render)
            _out.print(f"rendered {render}")
