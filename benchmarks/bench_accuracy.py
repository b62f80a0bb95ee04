"""Accuracy per CPU minute on real CMU motion capture: zero-velocity, today's dct_mlp recipe and the
position-aware recipe, each trained for the same wall-clock budget in the same run, scored under
protocol ``cmu256`` (MPJPE mm over the CMU-38 joints, root zeroed; Euler as martinez8) per horizon.

The data is CMU-Mocap of Li et al. 2018 (exp-map text, train / test folders), packed once to a
cmu117 store at 25 fps with shapecast's own ``pack cmu``. Each recipe is a config under
``configs/cmu/`` trained with ``optim.minutes`` set to ``--minutes`` and no validation, so the
test windows never choose the checkpoint (``last.pt`` is scored).

    .venv/bin/python benchmarks/bench_accuracy.py --minutes 15 --data ../shared/data/cmu-li2018

A recipe may carry changes to its config, ``RECIPE:KEY=VALUE[:KEY=VALUE...]`` (``--set`` syntax):
``--recipes best15,best15:model.physics_floor=true`` compares best15 with and without the physics
floor. ``--parallel`` trains the recipes at once, one thread each (on a 2-core machine the same budget
then buys each recipe one core). Beside them: zero-velocity, constant velocity and the damped
extrapolation fitted on the store's train split. Prints the MPJPE and Euler tables and writes ``results.md``,
``results.json``, ``config.yaml`` and ``mpjpe.png`` (error per horizon) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

import torch
import yaml

from shapecast.data.packing import pack
from shapecast.evaluation.evaluate import evaluate_predictors, load_eval_data
from shapecast.evaluation.protocols import get_protocol
from shapecast.fileio import atomic_write_text, save_figure
from shapecast.forecast.checkpoint import load_checkpoint
from shapecast.forecast.predictor import BASELINES, Predictor, baseline_predictor
from shapecast.training.config import budget_run_overrides, load_config
from shapecast.training.trainer import train

ROOT = Path(__file__).resolve().parents[1]
PROTOCOL = "cmu256"


def _train(recipe: str, store: Path, out_dir: Path, minutes: float, seed: int, threads: int) -> Path:
    """``recipe``: ``name`` of configs/cmu/<name>.yaml, with ``:KEY=VALUE`` changes after it."""
    name, *changes = recipe.split(":")
    overrides = [*budget_run_overrides(store, out_dir, minutes, seed, threads), *changes]
    train(load_config(ROOT / "configs" / "cmu" / f"{name}.yaml", overrides))
    return out_dir / "last.pt"


def _folder(recipe: str) -> str:
    """The run folder of a recipe with changes:
    ``best15:model.physics_floor=true`` -> ``best15__model.physics_floor-true``."""
    return recipe.replace(":", "__").replace("=", "-").replace("/", "_")


def _train_star(args) -> Path:
    return _train(*args)


def _table(title: str, metric: str, rows: dict[str, dict[float, float]], horizons: list[float], unit: str) -> str:
    best = {h: min(r[h] for r in rows.values()) for h in horizons}
    lines = [
        f"**{title}** ({unit}, mean over actions)",
        "",
        "| model | " + " | ".join(f"{h:g} ms" for h in horizons) + " |",
        "|---" * (len(horizons) + 1) + "|",
    ]
    for label, row in rows.items():
        cells = [
            f"**{row[h]:.{2 if metric == 'euler' else 1}f}**"
            if row[h] == best[h]
            else f"{row[h]:.{2 if metric == 'euler' else 1}f}"
            for h in horizons
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _plot(path: Path, rows: dict[str, dict[float, float]], horizons: list[float]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for label, row in rows.items():
        ax.plot(horizons, [row[h] for h in horizons], marker="o", label=label)
    ax.set_xlabel("horizon (ms)")
    ax.set_ylabel("MPJPE (mm)")
    ax.set_title(f"{PROTOCOL}: CMU-Mocap test, equal training budget")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=15.0, help="training budget per recipe")
    ap.add_argument(
        "--data", type=Path, required=True, help="CMU-Mocap exp-map folder (train/ and test/) or a packed cmu117 store"
    )
    ap.add_argument("--recipes", default="dct_mlp,best15", help="configs/cmu/<recipe>.yaml to train, comma-separated")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "accuracy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parallel", action="store_true", help="train the recipes at once, one thread each")
    ap.add_argument("--threads", type=int, default=2, help="threads per recipe when not --parallel")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    recipes = [r for r in args.recipes.split(",") if r]
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    atomic_write_text(args.out / "config.yaml", yaml.safe_dump(settings, sort_keys=False))

    store = args.data
    if store.is_dir():
        store = args.out / "cmu_li2018.h5"
        if not store.exists():
            pack("cmu", args.data, store, fps=25.0, progress=False)
    jobs = [
        (r, store, args.out / _folder(r), args.minutes, args.seed, 1 if args.parallel else args.threads)
        for r in recipes
    ]
    t0 = time.perf_counter()
    if args.parallel:
        with mp.get_context("spawn").Pool(len(jobs)) as pool:
            checkpoints = pool.map(_train_star, jobs)
    else:
        checkpoints = [_train(*job) for job in jobs]
    trained_s = time.perf_counter() - t0

    torch.set_num_threads(args.threads)
    data = load_eval_data(store, "test")
    protocol = get_protocol(PROTOCOL)
    horizons = list(protocol.horizons_ms)
    predictors = {
        b: baseline_predictor(b, data) for b in BASELINES
    }  # damped_velocity: fitted on the store's train split
    for recipe, ckpt in zip(recipes, checkpoints):
        predictor = Predictor.load(ckpt, device="cpu")
        steps = load_checkpoint(ckpt)["step"]
        predictors[f"{recipe} ({steps} steps)"] = predictor
    results = evaluate_predictors(list(predictors.values()), data, protocol)
    rows = {
        m: {label: {h: r.value("average", m, h) for h in horizons} for label, r in zip(predictors, results)}
        for m in ("mpjpe_mm", "euler")
    }

    head = (
        f"`benchmarks/bench_accuracy.py --minutes {args.minutes:g}{' --parallel' if args.parallel else ''}` "
        f"({time.strftime('%Y-%m-%d')}, training {trained_s / 60:.1f} min wall clock)"
    )
    md = [
        head,
        "",
        _table(f"{PROTOCOL} MPJPE", "mpjpe_mm", rows["mpjpe_mm"], horizons, "mm"),
        "",
        _table(f"{PROTOCOL} Euler", "euler", rows["euler"], horizons, "rad"),
    ]
    print("\n".join(md), flush=True)
    atomic_write_text(args.out / "results.md", "\n".join(md) + "\n")
    atomic_write_text(
        args.out / "results.json",
        json.dumps({m: {k: {str(h): v for h, v in r.items()} for k, r in t.items()} for m, t in rows.items()}, indent=1)
        + "\n",
    )
    _plot(args.out / "mpjpe.png", rows["mpjpe_mm"], horizons)
    print(f"wrote {args.out / 'results.md'}")


if __name__ == "__main__":
    main()
