"""``shapecast evaluate``: score checkpoints and baselines on a store under a protocol;
``shapecast benchmark``: train (or load) every model of a suite, evaluate all, write one report."""

from __future__ import annotations

import warnings
from pathlib import Path

import typer
from rich.console import Console

from shapecast.cli._console import warn
from shapecast.errors import InputError

_out = Console()


def register(app: typer.Typer) -> None:
    @app.command("evaluate")
    def evaluate(
        data: Path = typer.Option(..., "--data", "-d", help="Packed store (.h5) whose test split is scored."),
        checkpoint: list[Path] = typer.Option(
            [],
            "--checkpoint",
            "-c",
            help="A trained checkpoint, or a bundled one by name (dct_mlp, martinez, sampler); repeat for several.",
        ),
        model: list[str] = typer.Option(
            [],
            "--model",
            "-m",
            help="A parameter-free baseline by name (zero_velocity, constant_velocity, damped_velocity); repeat for "
            "several.",
        ),
        protocol: str = typer.Option(
            "martinez8",
            "--protocol",
            "-p",
            help="martinez8 | mao256 | cmu256 | thesis1000 | all (all:STRIDE); or the stochastic diverse_h36m | "
            "diverse_cmu (K futures per window: APD, ADE, FDE, MMADE, MMFDE; docs/diverse.md).",
        ),
        stride: int = typer.Option(None, "--stride", help="Window stride of protocol 'all' (default 5)."),
        split: str = typer.Option("test", "--split", help="Store split to evaluate; all: every sequence of the store."),
        horizons: str = typer.Option(
            None, "--horizons", help="Comma-separated horizons in ms (default: the protocol's)."
        ),
        out: Path = typer.Option(Path("results"), "--out", "-o", help="Output folder."),
        renders: int = typer.Option(
            1, "--renders", help="Sample renders per action (GT beside every model), 0 for none."
        ),
        html: bool = typer.Option(
            False,
            "--html",
            help="Also write samples/samples.html: the sample windows in 3D, one self-contained page (no server).",
        ),
        device: str = typer.Option("cpu", "--device", help="cpu, cuda, cuda:1, ..."),
        batch_size: int = typer.Option(256, "--batch-size", help="Windows per forward pass."),
        std_filter: str = typer.Option(
            "truth",
            "--std-filter",
            help="Euler columns kept by the std over the scored frames of the ground truth (truth: the protocol as "
            "stated, the published zero-velocity rows) or of the prediction (prediction: Martinez et al.'s "
            "translate.py, the published model rows).",
        ),
        samples: int = typer.Option(
            None, "--samples", help="Stochastic protocols: futures drawn per window (default: the protocol's K, 50)."
        ),
        seed: int = typer.Option(0, "--seed", help="Stochastic protocols: seed of the drawn futures."),
        baselines: bool = typer.Option(
            True,
            "--baselines/--no-baselines",
            help="Where the table is MPJPE (mao256, cmu256, all; joint "
            "positions): zero_velocity, constant_velocity and damped_velocity beside the models.",
        ),
        fit_data: Path = typer.Option(
            None, "--fit-data", help="Store whose train split damped_velocity is fitted on (default: --data)."
        ),
    ) -> None:
        """Per action x horizon tables (Markdown, CSV, results.json), rank tables and error curves;
        for a stochastic protocol, one table of APD / ADE / FDE / MMADE / MMFDE."""
        from shapecast.evaluation.protocols import PROTOCOLS
        from shapecast.tasks.evaluate import run_evaluation

        if not checkpoint and not model:
            raise InputError("give at least one --checkpoint or --model")
        if protocol in PROTOCOLS and PROTOCOLS[protocol].stochastic:
            _evaluate_diverse(data, list(checkpoint), list(model), protocol, out, split, samples, seed, device)
            return
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run = run_evaluation(
                data,
                list(checkpoint),
                list(model),
                protocol,
                out,
                stride=stride,
                split=split,
                horizons_ms=None if horizons is None else _parse_horizons(horizons),
                renders=renders,
                device=device,
                batch_size=batch_size,
                std_filter=std_filter,
                html=html,
                baselines=baselines,
                fit_data=fit_data,
            )
        for message in dict.fromkeys(str(w.message) for w in caught):  # each once, however many batches raised it
            warn(message, _out)
        print_summary(run)
        _out.print(
            f"wrote {run.paths['md']}, {run.paths['csv'].name}, {run.paths['json'].name} and plots in {Path(out)}"
        )

    @app.command(
        "benchmark",
        help="Train or load every model of the suite, evaluate them all, write one report "
        "(thesis Tables 6-9, Figs 39-40).",
    )
    def benchmark(
        config: Path = typer.Option(Path("benchmarks/suite_cmu_smpl.yaml"), "--config", help="Suite YAML."),
        out: Path = typer.Option(None, "--out", "-o", help="Report folder (default: the suite's)."),
        retrain: bool = typer.Option(False, "--retrain", help="Train again even where a checkpoint exists."),
        device: str = typer.Option("cpu", "--device"),
    ) -> None:
        from shapecast.tasks.benchmark import run_suite

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            report = run_suite(config, out_dir=out, retrain=retrain, device=device)
        for w in caught:
            warn(w.message, _out)
        _out.print(f"wrote {report}")


def _evaluate_diverse(data, checkpoints, models, protocol, out, split, samples, seed, device) -> None:
    from rich.table import Table

    from shapecast.evaluation.diversity import DIVERSITY_METRICS
    from shapecast.tasks.diverse import run_diverse_evaluation

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = run_diverse_evaluation(
            data, checkpoints, models, protocol, out, split, samples, seed, device
        )  # batches of 32: the draws' seeds
    for message in dict.fromkeys(str(w.message) for w in caught):
        warn(message, _out)
    first = run.results[0]
    table = Table(title=f"{run.protocol}: {first.windows} windows, K = {first.samples} (metres)")
    table.add_column("model")
    for m in DIVERSITY_METRICS:
        table.add_column(m.upper(), justify="right")
    for r in run.results:
        table.add_row(r.model, *[f"{r.metrics[m]:.3f}" for m in DIVERSITY_METRICS])
    _out.print(table)
    _out.print(f"wrote {run.paths['md']}, {run.paths['json'].name} and {run.paths['config'].name} in {Path(out)}")


def _parse_horizons(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise InputError(f"--horizons must be comma-separated numbers in ms, got {text!r}") from None
    if not values or min(values) <= 0:
        raise InputError(f"--horizons must be positive, got {text!r}")
    return values


def print_summary(run, metric: str | None = None) -> None:
    """The average-over-actions table of ``metric`` (default: the protocol's primary one)."""
    from rich.table import Table

    from shapecast.evaluation.report import _fmt

    metric, hs, results = metric or run.primary_metric, run.horizons_ms, run.results
    table = Table(title=f"{run.protocol}: {metric}, average over {len(results[0].curves)} actions")
    table.add_column("model")
    for h in hs:
        table.add_column(f"{h:g} ms", justify="right")
    for r in results:
        table.add_row(r.model, *[_fmt(metric, r.value("average", metric, h)) for h in hs])
    _out.print(table)
