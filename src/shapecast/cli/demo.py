"""``shapecast demo``: the main job on the bundled sample, in a few minutes on a laptop CPU.

Forecasts the bundled CMU-SMPL test sequences with the pretrained checkpoints, prints their error
table beside the baselines (zero-velocity, constant velocity, the damped extrapolation fitted on the
sample's train split) and writes a GIF (ground truth beside the predictions) into the output
folder, with the full report (Markdown, CSV, JSON, curves) next to it. Then the same models on motion
from a source outside their training data: the bundled video sample (SMPL fitted to two real videos
by shapecast's video pipeline), its MPJPE table printed and its report and GIFs in ``<out>/outside``.
Last, the bundled sampler's futures of one test clip as translucent bodies (``<out>/sampled_futures.gif``).
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import typer
from rich.console import Console

from shapecast.cli._console import warn

_out = Console()
# The clip and first observed frame of the sampled-futures GIF: window washing, where the arms may go many ways.
SAMPLED_CLIP, SAMPLED_START = "test.washwindow_1", 200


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
        from shapecast.forecast.predictor import BASELINES, BUNDLED, bundled_checkpoint, load_predictor
        from shapecast.sample_data import CMU_SMPL, VIDEO_SMPL

        started = time.perf_counter()
        forecasters = [name for name in BUNDLED if name != "sampler"]  # the sampler draws futures: its picture below
        predictors = [load_predictor(bundled_checkpoint(name), device) for name in forecasters]
        _out.print(
            f"data: {CMU_SMPL.name} (CMU motion capture retargeted to SMPL), models: {', '.join(forecasters)} + "
            f"{', '.join(BASELINES)}"
        )
        run = _evaluate(
            CMU_SMPL,
            predictors,
            protocol,
            out,
            device,
            f"shapecast demo: {protocol} on the bundled CMU-SMPL test split",
        )
        print_summary(run, "euler")
        print_summary(run, "mpjpe_mm")
        _out.print(
            f"\n[bold]Outside the training data:[/] {VIDEO_SMPL.name}, motion from real videos (SMPL fitted by "
            "shapecast's video pipeline), a source none of the models was trained on"
        )
        # An action-conditioned model needs one of its training actions; video motion has none.
        left_out = [f"{p.model_name} ({Path(p.source).name})" for p in predictors if p.actions]
        intro = (
            "Motion from a source outside the models' training data: SMPL fitted by shapecast's video pipeline to "
            f"real videos ({VIDEO_SMPL.name}; pose_squats is a 5 fps video, upsampled to 25 fps by slerp)."
        )
        if left_out:
            note = (
                f"{', '.join(left_out)}: conditioned on the CMU action labels, which video motion lacks: left out here"
            )
            _out.print(f"[yellow]note:[/] {note}", highlight=False)
            intro += f" {note}."
        outside = _evaluate(
            VIDEO_SMPL,
            [p for p in predictors if not p.actions],
            protocol,
            Path(out) / "outside",
            device,
            f"shapecast demo: {protocol} on the bundled video sample (real videos, outside the training data)",
            intro=intro,
        )
        print_summary(outside, "mpjpe_mm")
        from shapecast.tasks.diverse import render_sampled_futures

        render_sampled_futures(
            CMU_SMPL, SAMPLED_CLIP, Path(out) / "sampled_futures.gif", start=SAMPLED_START, device=device
        )
        _out.print(
            f"\n[bold]Many futures:[/] the bundled sampler's 8 futures of 2 s after 1 s of {SAMPLED_CLIP} "
            "(docs/diverse.md)"
        )
        gifs = sorted(Path(out).rglob("*.gif"))
        _out.print(f"report: {run.paths['md']}, outside the training data: {outside.paths['md']}")
        for g in gifs:
            _out.print(f"animation: {g}")
        _out.print(f"done in {time.perf_counter() - started:.0f} s")


def _evaluate(data: Path, predictors: list, protocol: str, out: Path, device: str, title: str, intro: str = ""):
    """One ``run_evaluation`` of ``predictors`` beside the baselines (the damped one fitted on the
    bundled sample's train split, the models' training data), one GIF per action; its warnings printed."""
    from shapecast.forecast.predictor import BASELINES
    from shapecast.sample_data import CMU_SMPL
    from shapecast.tasks.evaluate import run_evaluation

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = run_evaluation(
            data,
            [],
            list(BASELINES),
            protocol,
            out,
            renders=1,
            device=device,
            predictors=predictors,
            title=title,
            intro=intro,
            fit_data=CMU_SMPL,
        )
    for w in caught:
        warn(w.message, _out)
    return run
