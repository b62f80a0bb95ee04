"""One run of the stochastic protocol (``shapecast evaluate --protocol diverse_h36m``): load the
store and the models (samplers draw futures, deterministic models count as K copies of their one
forecast), score them all (``shapecast.evaluation.diversity``), write the table. And the picture of
the demo: the bundled sampler's futures of one bundled test clip (``render_sampled_futures``)."""

from __future__ import annotations

import json
import platform
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from shapecast._version import __version__
from shapecast.errors import InputError
from shapecast.evaluation.diversity import DIVERSITY_METRICS, Copies, DiversityResult, evaluate_diversity
from shapecast.evaluation.evaluate import load_eval_data, model_label
from shapecast.evaluation.protocols import get_protocol
from shapecast.fileio import atomic_write_text
from shapecast.forecast.predictor import Predictor, baseline_predictor, load_predictor
from shapecast.progress import progress_bar

__all__ = ["DiverseRun", "as_sampler", "diversity_table_md", "run_diverse_evaluation", "render_sampled_futures"]


@dataclass
class DiverseRun:
    results: list[DiversityResult]
    paths: dict[str, Path]
    protocol: str


def as_sampler(predictor: Predictor) -> Predictor | Copies:
    """A Predictor of a sampler as it is; any other predictor as ``Copies`` of its one future."""
    return predictor if predictor.model.stochastic else Copies(predictor)


def diversity_table_md(results: list[DiversityResult], extra: dict[str, dict[str, str]] | None = None) -> str:
    """A Markdown table, one row per model: APD, ADE, FDE, MMADE, MMFDE (metres), best ADE..MMFDE
    in bold; ``extra`` {model: {column: text}} adds columns."""
    columns = list(next(iter(extra.values())).keys()) if extra else []
    head = "| model | " + " | ".join(m.upper() for m in DIVERSITY_METRICS) + "".join(f" | {c}" for c in columns) + " |"
    rule = "|---|" + "---:|" * (len(DIVERSITY_METRICS) + len(columns))
    best = {m: min(r.metrics[m] for r in results) for m in DIVERSITY_METRICS if m != "apd"}
    rows = []
    for r in results:
        cells = [
            f"**{r.metrics[m]:.3f}**"
            if m in best and r.metrics[m] == best[m] and len(results) > 1
            else f"{r.metrics[m]:.3f}"
            for m in DIVERSITY_METRICS
        ]
        cells += [(extra or {}).get(r.model, {}).get(c, "") for c in columns]
        rows.append(f"| {r.model} | " + " | ".join(cells) + " |")
    return "\n".join([head, rule, *rows])


def run_diverse_evaluation(
    data_path: str | Path,
    checkpoints: list[Path],
    models: list[str],
    protocol_name: str,
    out_dir: str | Path,
    split: str = "test",
    samples: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    predictors: list | None = None,
) -> DiverseRun:
    """Score every checkpoint, named baseline and given predictor; write ``out_dir``/report.md,
    results.json and config.json."""
    try:
        protocol = get_protocol(protocol_name, stochastic=True)
    except ValueError as e:
        raise InputError(str(e)) from None
    data = load_eval_data(data_path, split)
    preds = list(predictors or [])
    preds += [load_predictor(c, device) for c in checkpoints]
    preds += [baseline_predictor(m, data, device) for m in models]
    if not preds:
        raise InputError("nothing to evaluate: give a checkpoint or a model name")
    names = [model_label(p) for p in preds]
    sources = [p.source or n for p, n in zip(preds, names)]
    for i, p in enumerate(preds):  # two checkpoints of one model: tell them apart by file
        p.name = f"{names[i]} ({Path(sources[i]).stem})" if names.count(names[i]) > 1 else names[i]
    samplers = [as_sampler(p) for p in preds]
    with progress_bar() as progress:
        results = evaluate_diversity(samplers, data, protocol, samples, seed, device=device, progress=progress)
    kind = {
        r.model: {"kind": "sampler" if s is p else "one future, K copies"} for r, s, p in zip(results, samplers, preds)
    }
    first = results[0]
    intro = (
        f"{protocol.description}.\n\nStore `{data_path}` (split {split}, {data.representation.name}, {data.fps:g} "
        f"fps): {first.windows} windows, K = {first.samples} futures each, seed {seed}; multi-modal ground truth: "
        f"{first.multimodal_mean:.1f} windows on average within {protocol.multimodal_threshold_m:g} m of the last "
        f"observed pose; their own APD (the spread of real futures after similar poses) {first.ground_truth_apd:.2f}. "
        "Metres; APD: higher is more diverse; the others: lower is better."
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"md": out / "report.md", "json": out / "results.json", "config": out / "config.json"}
    atomic_write_text(
        paths["md"],
        f"# shapecast evaluate: {protocol.name} on "
        f"{Path(data_path).name}\n\n{intro}\n\n{diversity_table_md(results, kind)}\n",
    )
    atomic_write_text(paths["json"], json.dumps([asdict(r) for r in results], indent=2))
    config = {
        "command": "evaluate",
        "data": str(data_path),
        "split": split,
        "representation": data.representation.name,
        "fps": data.fps,
        "protocol": {k: v for k, v in asdict(protocol).items() if k != "description"},
        "samples": first.samples,
        "seed": seed,
        "models": [{"name": p.name, "source": s, "scored_as": kind[p.name]["kind"]} for p, s in zip(preds, sources)],
        "device": device,
        "shapecast": __version__,
        "torch": torch.__version__,
        "python": platform.python_version(),
    }
    atomic_write_text(paths["config"], json.dumps(config, indent=2))
    return DiverseRun(results, paths, protocol.name)


def render_sampled_futures(
    store: str | Path,
    sequence: str,
    out_path: str | Path,
    start: int = 0,
    k: int = 8,
    seed: int = 0,
    size: int = 320,
    checkpoint: str | Path | None = None,
    device: str = "cpu",
) -> Path:
    """``k`` futures of ``sequence`` of ``store`` drawn by a sampler (default: the bundled one) from
    its ``past_frames`` frames at ``start``, 2 s each, drawn as translucent bodies to ``out_path``
    (.gif / .mp4 / .png strip)."""
    from shapecast.data.formats import read_any
    from shapecast.forecast.predictor import bundled_checkpoint
    from shapecast.rendering import render_samples

    predictor = load_predictor(checkpoint or bundled_checkpoint("sampler"), device)
    motion = read_any(store, sequence=sequence)
    observed = motion.slice(start, start + predictor.past_frames)
    if observed.num_frames < predictor.past_frames:
        raise InputError(f"{sequence} has no {predictor.past_frames} frames from {start}", store)
    futures = predictor.sample(observed, round(2.0 * predictor.fps), k=k, seed=seed)
    return render_samples(futures, out_path, size=size, fps=12.5, title=f"{k} futures of {sequence}", progress=False)
