"""``shapecast export``: a motion as BVH (``export motion.npz -o motion.bvh``) or a trained model
as ONNX (``export --checkpoint C -o model.onnx``); the output's suffix says which."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from shapecast.errors import InputError

_out = Console()
BVH_UNITS_M = {"m": 1.0, "cm": 0.01}


def register(app: typer.Typer) -> None:
    @app.command(
        "export",
        help="Write a motion as BVH (SMPL-24 skeleton of its betas, root translation, its frame rate), "
        "or a model as ONNX.",
    )
    def export(
        input: Path | None = typer.Argument(
            None, help="SMPL motion (.npz: converted, fitted from video, predicted, sampled) to write as BVH."
        ),
        output: Path = typer.Option(
            ..., "-o", "--output", help="File to write: .bvh (the motion INPUT) or .onnx (the model of --checkpoint)."
        ),
        split_predicted: bool = typer.Option(
            False,
            "--split-predicted",
            help="BVH: write the observed and the predicted frames as two takes, NAME_observed.bvh and "
            "NAME_predicted.bvh.",
        ),
        unit: str = typer.Option(
            "m", "--unit", help="BVH length unit: m (Blender's importer at scale 1) or cm (Maya, MotionBuilder)."
        ),
        checkpoint: Path | None = typer.Option(
            None,
            "--checkpoint",
            "-c",
            help="Trained checkpoint (or a bundled one by name: dct_mlp, martinez) to export as ONNX (-o model.onnx).",
        ),
        frames: int = typer.Option(25, "--frames", "-n", help="ONNX: frames the exported graph predicts."),
    ) -> None:
        suffix = output.suffix.lower()
        if checkpoint is not None:
            if input is not None:
                raise InputError("give a motion INPUT (written as BVH) or --checkpoint (written as ONNX), not both")
            if suffix != ".onnx":
                raise InputError("--checkpoint exports a model: the output must end in .onnx", output)
            from shapecast.forecast.onnx_export import export_onnx

            export_onnx(checkpoint, output, frames=frames)
            _out.print(f"wrote {output}", highlight=False, soft_wrap=True)
            return
        if input is None:
            raise InputError(
                "give the motion to export (shapecast export motion.npz -o motion.bvh), or --checkpoint for ONNX"
            )
        if output.resolve() == input.resolve():
            raise InputError("the output would overwrite the input; choose another --output", output)
        if suffix == ".onnx":
            raise InputError("an .onnx output is a model: give its --checkpoint (a motion exports as .bvh)", output)
        if suffix != ".bvh":
            raise InputError(
                f"cannot export a motion as {suffix or 'a suffix-less file'}: the output must end in .bvh", output
            )
        if unit not in BVH_UNITS_M:
            raise InputError(f"--unit must be one of {', '.join(BVH_UNITS_M)}, got {unit!r}")
        from shapecast.cli._console import read_motion_file
        from shapecast.data.formats.bvh_write import export_bvh

        motion = read_motion_file(input, None, _out)
        if motion.representation != "smpl72":
            raise InputError(
                f"{motion.representation} motion, not SMPL: only SMPL motion exports as SMPL-24 BVH", input
            )
        pf = motion.predicted_from
        for path, first, n in export_bvh(motion, output, BVH_UNITS_M[unit], split_predicted):
            predicted = "" if pf is None or split_predicted else f", predicted from frame {pf}"
            _out.print(
                f"wrote {path}: {n} frames (from frame {first}) at {motion.fps:g} fps, SMPL-24 in {unit}{predicted}",
                highlight=False,
                soft_wrap=True,
            )
