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
        input: Path = typer.Option(
            ..., "--input", "-i", help="Observed motion: any file shapecast reads (AMASS .npz, H3.6M/CMU text, ...)."
        ),
        output: Path = typer.Option(
            ..., "--output", "-o", help="Output .npz: the input motion with the predicted frames appended."
        ),
        checkpoint: Path = typer.Option(
            None,
            "--checkpoint",
            "-c",
            help="Trained checkpoint, or a bundled one by name: dct_mlp (the default), martinez, sampler.",
        ),
        model: str = typer.Option(
            None, "--model", "-m", help="Use a baseline instead (zero_velocity, constant_velocity)."
        ),
        frames: int = typer.Option(25, "--frames", "-n", help="Frames to predict."),
        action: str = typer.Option(
            None,
            "--action",
            help="Action label, for models trained with action one-hots (default: the motion's own; none: the "
            "no-action input, with a warning).",
        ),
        sequence: str = typer.Option(
            None, "--sequence", help="Sequence name, for files that hold several (stores, thesis HDF5)."
        ),
        render: Path = typer.Option(None, "--render", help="Also render the result (.gif / .mp4 / .png)."),
        device: str = typer.Option("cpu", "--device", help="cpu, cuda, cuda:1, mps or auto."),
        range_check: bool = typer.Option(
            True,
            "--range-check/--no-range-check",
            help="Score the observed SMPL poses with the bundled pose prior; out of range, blend the "
            "checkpoint's forecast towards zero-velocity (baselines are not checked).",
        ),
        samples: int = typer.Option(
            0,
            "--samples",
            help="Also draw K futures (a sampler checkpoint; without --checkpoint, the bundled sampler): "
            "the output gets sample_features (K, FRAMES, D) beside the deterministic forecast (docs/diverse.md).",
        ),
        seed: int = typer.Option(
            0, "--seed", help="Seed of the --samples futures (the same seed draws the same futures)."
        ),
    ) -> None:
        """Predict FRAMES frames after the end of the input and save observed + predicted frames
        (with --samples K, also K sampled futures of them)."""
        import warnings

        from shapecast.cli._console import read_motion_file
        from shapecast.errors import InputError
        from shapecast.forecast.predictor import Predictor

        if checkpoint is not None and model is not None:
            raise InputError("give --checkpoint or --model, not both")
        if output.resolve() == input.resolve():
            raise InputError("the output would overwrite the input motion; choose another --output", output)
        if render is not None:
            from shapecast.rendering.output import check_output_path

            check_output_path(render)  # before anything is written
        motion = read_motion_file(input, sequence, _out)
        if samples < 0:
            raise InputError(f"--samples must be >= 0, got {samples}")
        if samples and checkpoint is None and model is None:
            checkpoint = Path("sampler")  # the bundled sampler: futures need a model that draws them
        if model is not None:
            predictor = Predictor.from_model(model, representation=motion.representation, fps=motion.fps, device=device)
        else:
            predictor = Predictor.load(checkpoint, device=device, range_check=range_check)
        drawn = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = predictor.predict(motion, frames=frames, action=action)
                if samples:
                    drawn = predictor.sample(motion, frames=frames, k=samples, seed=seed, action=action)
            except InputError as e:  # name the file given, not the one the motion was converted from
                if e.path is None or e.path != motion.source:
                    raise
                raise InputError(e.problem, input) from None
        note = predictor.last_range_check.note() if predictor.last_range_check is not None else ""
        for w in dict.fromkeys(str(w.message) for w in caught):
            if w != note:
                warn(w, _out)
        if drawn:
            import numpy as np

            from shapecast.data.forecast_samples import save_forecast_samples

            save_forecast_samples(result, np.stack([m.features[m.predicted_from :] for m in drawn]), output, seed)
            _out.print(
                f"{predictor.model_name}: {result.predicted_from} observed + {frames} predicted frames at "
                f"{result.fps:g} fps, the mode and {samples} sampled futures (seed {seed}) -> {output}"
            )
        else:
            result.save(output)
            _out.print(
                f"{predictor.model_name}: {result.predicted_from} observed + {frames} predicted frames at "
                f"{result.fps:g} fps -> {output}"
            )
        if note:
            _out.print(f"[yellow]note:[/] {note}", highlight=False)
        if render is not None:
            from shapecast.rendering import render_motion, render_samples
            from shapecast.rendering.timeline import forecast_frames

            if drawn:
                render_samples(drawn, render)  # the futures fanning out from the observed motion
            else:
                # One body, observed + predicted: the renderer marks the frames after predicted_from.
                render_motion(result, None, render, frames=forecast_frames(result.predicted_from, result.fps))
            _out.print(f"rendered {render}")
