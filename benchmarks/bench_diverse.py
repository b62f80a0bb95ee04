"""Many futures on real CMU motion capture: zero-velocity, the deterministic dct_mlp (K copies of
its one future) and the sampler (docs/diverse.md), each trained for the same CPU budget, scored
under ``diverse_cmu`` (the CMU variant of the stochastic protocol: APD, ADE, FDE, MMADE, MMFDE in
metres, K = 50), and the time to draw 50 futures of 2 s for one input.

The data is CMU-Mocap of Li et al. 2018 (exp-map text, train / test folders), packed once at 50 Hz
as ``cmu_joints48`` (16 joints relative to the root, global rotation kept) with shapecast's own
``pack cmu``. The sampler variants are ``configs/cmu/sampler.yaml`` with ``model.objective`` set
(``--variants``); dct_mlp is siMLPe's network on the same data, augmentation, budget and schedule
(25 frames per pass, fed back to 100). No validation: the test windows never pick a checkpoint.

    .venv/bin/python benchmarks/bench_diverse.py --minutes 10 --data ../shared/data/cmu-li2018

Prints the table and writes ``results.md``, ``results.json``, ``config.yaml`` and ``diverse.png``
(best-of-K error against diversity) into ``--out``; ``--reuse`` scores the checkpoints a previous
run left there instead of training again.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from shapecast.data.packing import pack
from shapecast.evaluation.diversity import Copies, evaluate_diversity
from shapecast.evaluation.evaluate import load_eval_data
from shapecast.evaluation.protocols import get_protocol
from shapecast.fileio import atomic_write_text, save_figure
from shapecast.forecast.checkpoint import load_checkpoint
from shapecast.forecast.predictor import Predictor, baseline_predictor, bundled_checkpoint
from shapecast.tasks.diverse import diversity_table_md
from shapecast.training.config import TrainConfig, budget_run_overrides, load_config
from shapecast.training.trainer import train

ROOT = Path(__file__).resolve().parents[1]
PROTOCOL = "diverse_cmu"


def _train_sampler(objective: str, store: Path, out_dir: Path, minutes: float, seed: int, threads: int) -> Path:
    overrides = [f"model.objective={objective}", *budget_run_overrides(store, out_dir, minutes, seed, threads)]
    train(load_config(ROOT / "configs" / "cmu" / "sampler.yaml", overrides))
    return out_dir / "last.pt"


def _train_dct_mlp(store: Path, out_dir: Path, minutes: float, seed: int, threads: int) -> Path:
    """siMLPe's network on the sampler's data, augmentation, optimiser and schedule."""
    sampler = load_config(
        ROOT / "configs" / "cmu" / "sampler.yaml", budget_run_overrides(store, out_dir, minutes, seed, threads)
    ).to_dict()
    sampler["model"] = {
        "name": "dct_mlp",
        "output_frames": 25,
        "num_blocks": 48,
        "layer_norm": True,
        "velocity_weight": 1.0,
    }
    sampler["data"]["future_frames"] = 25
    sampler["eval"]["future_frames"] = 25
    train(TrainConfig.from_dict(sampler))
    return out_dir / "last.pt"


def draw_time_ms(predictor: Predictor, frames: int, k: int = 50, repeats: int = 30) -> float:
    """Median wall time of one ``sample_features`` call: ``k`` futures of ``frames`` frames for one input."""
    past = np.zeros((predictor.past_frames, predictor.rep.dim), np.float32) + predictor.mean.cpu().numpy()
    predictor.sample_features(past, frames, k, seed=0)  # warm-up
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        predictor.sample_features(past, frames, k, seed=r)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def _plot(path: Path, results, labels: dict[str, str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    ax.axvline(results[0].ground_truth_apd, color="grey", ls="--", lw=1, label="APD of the multi-modal ground truth")
    for r in results:
        ax.scatter(r.metrics["apd"], r.metrics["ade"], s=40, label=labels[r.model])
        ax.annotate(
            f"FDE {r.metrics['fde']:.3f}",
            (r.metrics["apd"], r.metrics["ade"]),
            textcoords="offset points",
            xytext=(6, 4),
            fontsize=7,
        )
    ax.set_xlabel("APD (m): diversity of the 50 futures")
    ax.set_ylabel("ADE (m): best of the 50")
    ax.set_title(f"{PROTOCOL}: CMU-Mocap test, equal training budget")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="training budget per model")
    ap.add_argument(
        "--data",
        type=Path,
        required=True,
        help="CMU-Mocap exp-map folder (train/ and test/) or a packed cmu_joints48 store at 50 Hz",
    )
    ap.add_argument(
        "--variants",
        default="best_of_k,cvae",
        help="sampler objectives to train, comma-separated (configs/cmu/sampler.yaml)",
    )
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_diverse")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads for training, scoring and the timing")
    ap.add_argument("--reuse", action="store_true", help="score the checkpoints already in --out instead of training")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    variants = [v for v in args.variants.split(",") if v]
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    atomic_write_text(args.out / "config.yaml", yaml.safe_dump(settings, sort_keys=False))
    torch.set_num_threads(args.threads)

    store = args.data
    if store.is_dir():
        store = args.out / "cmu_joints48_50hz.h5"
        if not store.exists():
            pack("cmu", args.data, store, fps=50.0, representation="cmu_joints48", progress=False)
    t0 = time.perf_counter()
    jobs = {"dct_mlp": lambda d: _train_dct_mlp(store, d, args.minutes, args.seed, args.threads)}
    for v in variants:
        jobs[f"sampler {v}"] = lambda d, v=v: _train_sampler(v, store, d, args.minutes, args.seed, args.threads)
    checkpoints = {}
    for name, job in jobs.items():
        folder = args.out / name.replace(" ", "_")
        checkpoints[name] = folder / "last.pt" if args.reuse and (folder / "last.pt").exists() else job(folder)
    trained_s = time.perf_counter() - t0

    data = load_eval_data(store, "test")
    protocol = get_protocol(PROTOCOL, stochastic=True)
    zero = baseline_predictor("zero_velocity", data)
    zero.name = "zero_velocity"
    samplers, labels, draw_ms = [Copies(zero)], {"zero_velocity": "zero-velocity (K copies)"}, {}
    for name, ckpt in checkpoints.items():
        predictor = Predictor.load(ckpt, device="cpu")
        predictor.name = name
        steps = load_checkpoint(ckpt)["step"]
        if predictor.model.stochastic:
            samplers.append(predictor)
            labels[name] = f"{name} ({steps} steps)"
            draw_ms[name] = draw_time_ms(predictor, protocol.predicted_frames)
        else:
            samplers.append(Copies(predictor))
            labels[name] = f"{name}, K copies ({steps} steps)"
    bundled = Predictor.load(bundled_checkpoint("sampler"), device="cpu")
    bundled_ms = draw_time_ms(bundled, round(2.0 * bundled.fps))
    results = evaluate_diversity(samplers, data, protocol)

    for r in results:
        r.model = labels[r.model] if r.model in labels else r.model
    extra = {
        r.model: {"50 futures of 2 s": f"{draw_ms[n]:.1f} ms" if n in draw_ms else ""}
        for r, n in zip(results, ["zero_velocity", *checkpoints])
    }
    first = results[0]
    head = (
        f"`benchmarks/bench_diverse.py --minutes {args.minutes:g} --threads {args.threads}` "
        f"({time.strftime('%Y-%m-%d')}, training {trained_s / 60:.1f} min wall clock; {first.windows} test windows, K "
        f"= {first.samples}, multi-modal ground truth {first.multimodal_mean:.1f} windows on average, its own APD "
        f"{first.ground_truth_apd:.2f})"
    )
    md = [
        head,
        "",
        diversity_table_md(results, extra),
        "",
        f"The bundled sampler (smpl72, 25 fps): 50 futures of 2 s for one input in {bundled_ms:.1f} ms.",
    ]
    print("\n".join(md), flush=True)
    atomic_write_text(args.out / "results.md", "\n".join(md) + "\n")
    payload = {
        "protocol": PROTOCOL,
        "windows": first.windows,
        "samples": first.samples,
        "multimodal_mean": first.multimodal_mean,
        "ground_truth_apd": first.ground_truth_apd,
        "training_minutes": args.minutes,
        "rows": {r.model: r.metrics for r in results},
        "draw_50_futures_of_2s_ms": {
            **{labels[n]: v for n, v in draw_ms.items()},
            "bundled sampler (smpl72)": bundled_ms,
        },
    }
    atomic_write_text(args.out / "results.json", json.dumps(payload, indent=1) + "\n")
    _plot(args.out / "diverse.png", results, {r.model: r.model for r in results})
    print(f"wrote {args.out / 'results.md'}")


if __name__ == "__main__":
    main()
