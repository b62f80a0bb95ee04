"""Evaluation results as the field reads them: per action x horizon tables (Markdown, CSV, JSON rows),
the thesis's rank and "number of times best" table (its Table 9), and long-term error curves (its
Figures 39-40) as PNG.

``results.json`` is a list of rows ``{"model", "action", "metric", "horizon_ms", "value"}``;
``action`` is ``"average"`` for the mean over actions.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from shapecast.evaluation.evaluate import EvalResult, get_metric, metric_names
from shapecast.fileio import atomic_write_text, save_figure

__all__ = [
    "BASELINES",
    "result_rows",
    "horizon_table_md",
    "rank_table",
    "rank_table_md",
    "plot_curves",
    "write_report",
]

BASELINES = ("zero_velocity", "constant_velocity")
"""Parameter-free baselines: shown everywhere, left out of the rank tables (the thesis ranks networks)."""


def _fmt(metric: str, value: float) -> str:
    return f"{value:.{get_metric(metric).decimals}f}"


def _horizon_key(h: float):
    return int(h) if float(h).is_integer() else h


def result_rows(results: list[EvalResult], horizons_ms, metrics: tuple[str, ...] | None = None) -> list[dict]:
    """Flat rows for every model, action (then "average"), metric (default: every registered one)
    and horizon."""
    rows = []
    for r in results:
        for action in [*r.curves, "average"]:
            for m in metrics or metric_names():
                for h in horizons_ms:
                    rows.append(
                        {
                            "model": r.model,
                            "action": action,
                            "metric": m,
                            "horizon_ms": _horizon_key(h),
                            "value": r.value(action, m, h),
                        }
                    )
    return rows


def _best_mask(values: np.ndarray) -> np.ndarray:
    """(models, ...) -> bool of the same shape: the lowest value along axis 0 (ties: all of them)."""
    return np.isclose(values, values.min(axis=0, keepdims=True), rtol=0, atol=1e-12)


def horizon_table_md(results: list[EvalResult], metric: str, horizons_ms) -> str:
    """One Markdown table: a row per action x model (the best of each action and horizon in bold),
    then the averages."""
    head = "| action | model | " + " | ".join(f"{_horizon_key(h)} ms" for h in horizons_ms) + " |"
    lines = [head, "|" + "---|" * (2 + len(horizons_ms))]
    actions = [*results[0].curves, "average"]
    for action in actions:
        vals = np.array([[r.value(action, metric, h) for h in horizons_ms] for r in results])
        best = _best_mask(vals) if len(results) > 1 else np.zeros_like(vals, bool)
        for i, r in enumerate(results):
            cells = [f"**{_fmt(metric, v)}**" if b else _fmt(metric, v) for v, b in zip(vals[i], best[i])]
            name = f"**{action}**" if action == "average" else action
            lines.append(f"| {name} | {r.model} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def rank_table(results: list[EvalResult], metric: str, horizons_ms) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The thesis's Table 9 over the networks (baselines left out when a network is present).

    Returns (models, rank (M, H): rank 1 = lowest average error over actions, ties share the lower
    rank; best (M, H): over how many actions the model has the lowest error at that horizon)."""
    nets = [r for r in results if r.model not in BASELINES] or results
    avg = np.array([[r.value("average", metric, h) for h in horizons_ms] for r in nets])
    rank = 1 + (avg[None, :, :] < avg[:, None, :] - 1e-12).sum(axis=1)
    per_action = np.array([[[r.value(a, metric, h) for h in horizons_ms] for a in nets[0].curves] for r in nets])
    best = _best_mask(per_action).sum(axis=1)
    return [r.model for r in nets], rank, best


def rank_table_md(results: list[EvalResult], metric: str, horizons_ms) -> str:
    models, rank, best = rank_table(results, metric, horizons_ms)
    hs = [f"{_horizon_key(h)}" for h in horizons_ms]
    lines = [
        "| model | " + " | ".join(f"rank {h} ms" for h in hs) + " | " + " | ".join(f"best {h} ms" for h in hs) + " |",
        "|" + "---|" * (1 + 2 * len(hs)),
    ]
    for i, m in enumerate(models):
        lines.append(
            f"| {m} | " + " | ".join(str(v) for v in rank[i]) + " | " + " | ".join(str(v) for v in best[i]) + " |"
        )
    return "\n".join(lines) + "\n"


def plot_curves(
    results: list[EvalResult], metric: str, path: str | Path, actions: list[str] | None = None, title: str = ""
) -> Path:
    """Error per predicted frame (the thesis's long-term curves): one panel per action (and the
    average), one line per model. Writes a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    actions = list(actions or results[0].curves) + ["average"]
    cols = min(4, len(actions))
    rows = -(-len(actions) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False, sharex=True)
    for ax, action in zip(axes.flat, actions):
        curves = [r.average()[metric] if action == "average" else r.curves[action][metric] for r in results]
        for r, curve in zip(results, curves):
            t_ms = np.arange(1, len(curve) + 1) * 1000.0 / r.fps
            style = "--" if r.model in BASELINES else "-"
            ax.plot(t_ms, curve, style, label=r.model, linewidth=1.4)
        # A diverging model (constant velocity at long horizons) must not flatten all the others.
        typical = np.median(np.stack(curves), axis=0).max()
        ax.set_ylim(0, min(max(c.max() for c in curves), 1.8 * typical) * 1.05)
        ax.set_title(action)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(actions) :]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("prediction horizon (ms)")
    for ax in axes[:, 0]:
        ax.set_ylabel(metric)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    spare = axes.flat[len(actions) :]
    if len(spare):  # an empty panel holds the legend
        spare[0].legend(handles, labels, loc="center", fontsize=9, frameon=False)
    else:
        axes.flat[0].legend(fontsize=7)
    fig.suptitle(title or get_metric(metric).description)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def write_report(
    results: list[EvalResult],
    out_dir: str | Path,
    horizons_ms,
    primary_metric: str,
    config: dict,
    title: str = "shapecast evaluation",
    metrics: tuple[str, ...] | None = None,
    intro: str = "",
    samples: dict[str, Path] | None = None,
    notes: list[str] | None = None,
) -> dict[str, Path]:
    """Write results.json, results.csv, report.md (tables, rank table, plots, the ``samples``
    renders) and config.json into ``out_dir``; ``metrics`` default: every registered one. Returns {kind: path}."""
    out = Path(out_dir)
    metrics = metrics or metric_names()
    rows = result_rows(results, horizons_ms, metrics)
    paths = {
        "json": out / "results.json",
        "csv": out / "results.csv",
        "md": out / "report.md",
        "config": out / "config.json",
    }
    atomic_write_text(paths["json"], json.dumps(rows, indent=1) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["model", "action", "metric", "horizon_ms", "value"])
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(paths["csv"], buf.getvalue())
    atomic_write_text(paths["config"], json.dumps(config, indent=1, default=str) + "\n")

    md = [f"# {title}\n", intro] if intro else [f"# {title}\n"]
    r0 = results[0]
    counts = [
        f"{a}: {n}" + (f" ({r0.distinct[a]} distinct)" if r0.distinct.get(a, n) != n else "")
        for a, n in r0.windows.items()
    ]
    md.append(
        f"Protocol `{r0.protocol}`, {len(counts)} actions, windows per action: {', '.join(counts)}. "
        "Bold: lowest of each action and horizon.\n"
    )
    md.extend(f"Note: {n}.\n" for n in notes or [])
    for metric in ("euler", "mpjpe_mm"):
        if metric in metrics:
            png = plot_curves(results, metric, out / f"curves_{metric}.png")
            paths[f"curves_{metric}"] = png
    ordered = [primary_metric] + [m for m in metrics if m != primary_metric]
    for metric in ordered:
        md.append(f"## {metric}: {get_metric(metric).description}\n")
        md.append(horizon_table_md(results, metric, horizons_ms))
        if metric == primary_metric:
            md.append(f"### Rank of the average and number of times best ({metric})\n")
            md.append(
                'Rank 1 = lowest error averaged over actions; "best" = over how many actions the model has '
                "the lowest error at that horizon (the thesis's Table 9; baselines are not ranked).\n"
            )
            md.append(rank_table_md(results, metric, horizons_ms))
        if f"curves_{metric}" in paths:
            md.append(f"![{metric} per predicted frame]({paths[f'curves_{metric}'].name})\n")
    if samples:
        md.append("## Sample predictions\n")
        md.append(
            "The first window of each action: ground truth, then every model (frames after the last observed one).\n"
        )
        for label, path in samples.items():
            md.append(f"![{label}]({Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()})\n")
    atomic_write_text(paths["md"], "\n".join(md))
    return paths
