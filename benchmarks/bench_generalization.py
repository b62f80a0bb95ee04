"""Cross-source generalization: train on every source of the bundled sample but one, test on the one
left out, for each source; the baselines (zero-velocity, constant velocity, the damped-velocity
extrapolation fitted on the fold's training split) and the trained models per horizon, with each
one's ratio to zero-velocity, plus the bundled checkpoints on every source (in their training data
except li2018's test split); last, every model on the bundled video sample (SMPL fitted to real
videos: outside every fold's training data; the damped baseline fitted on the whole sample's train
split).

The sources are the bundled store's ``source_group``s (``shapecast.retarget.sample.SOURCE_GROUPS``):
li2018 (CMU exponential-map clips: the left-out test is its test split), asfamc, bvh131, salsa
(each left out whole); each left-out source is also scored played at half speed (``--slow``: the
sample rebuilt from ``--shared``'s 120 Hz takes at 50 fps and read at 25, as a slower performer
moves; the baselines' damping fitted at normal speed). Each fold trains every model with its
``configs/cmu_smpl/<model>.yaml``: for the recipe's own step count, as the bundled checkpoints were
trained (the default), or under the same wall-clock budget with ``--minutes`` (``optim.minutes``; on
a loaded machine that can be a fraction of the recipe's steps, and the table says how many were
reached), validating on nothing (the left-out source must not choose the checkpoint: ``last.pt`` is
scored). Protocol ``all`` (50 observed + 25 predicted
frames at 25 fps, every window 5 frames apart), MPJPE in mm (root zeroed), mean over actions.

    .venv/bin/python benchmarks/bench_generalization.py --out runs/generalization
    .venv/bin/python benchmarks/bench_generalization.py --set model.physics_floor=false --tag "no floor" \\
        --out runs/g_nofloor

``--set`` changes every model's recipe (an ablation), ``--step-fraction F`` gives every model that
fraction of its recipe's steps (the schedule scaled with it: shorter ablations), ``--tag`` names the
variant in the rows, ``--models-from DIR`` scores the fold models of an earlier run again (new tables,
no training), ``--checkpoint PATH`` scores a trained checkpoint beside the bundled ones.
Prints one table per left-out source and writes ``results.md`` / ``results.json`` / ``config.yaml``
(the resolved settings) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
import yaml

from shapecast.data.store import Store, StoreWriter
from shapecast.errors import InputError
from shapecast.evaluation.evaluate import evaluate_predictors, load_eval_data
from shapecast.evaluation.protocols import get_protocol
from shapecast.fileio import atomic_write_text
from shapecast.forecast.checkpoint import load_checkpoint
from shapecast.forecast.predictor import BASELINES, Predictor, baseline_predictor, bundled_checkpoint
from shapecast.retarget.sample import SOURCE_GROUPS, build_sample
from shapecast.sample_data import CMU_SMPL, VIDEO_SMPL
from shapecast.training.config import budget_run_overrides, load_config
from shapecast.training.trainer import train

ROOT = Path(__file__).resolve().parents[1]
HORIZONS_MS = (80, 160, 320, 400, 560, 1000)


def fold_store(bundled: Path, left_out: str, path: Path, fps: float | None = None) -> Path:
    """A store whose train split is every bundled train sequence of the other sources and whose test
    split is the left-out source (li2018: its test split). ``fps``: the rate its frames are read at
    (default the source store's; a store built at twice the rate read at this one plays at half speed)."""
    with Store(bundled) as src:
        fps = fps or src.fps
        group = {n: str(src.attrs(n).get("source_group", "li2018")) for n in src.sequence_names()}
        train_names = [n for n in src.split("train") if group[n] != left_out]
        test_names = (
            src.split("test") if left_out == "li2018" else [n for n in src.split("train") if group[n] == left_out]
        )
        with StoreWriter(
            path,
            kind=src.kind,
            representation=src.representation,
            fps=fps,
            acknowledgement=src.acknowledgement,
            actions=src.actions,
            attrs={"canonical_smpl": src.canonical_smpl, "left_out": left_out},
        ) as w:
            for split, names in (("train", train_names), ("test", test_names)):
                for n in names:
                    a = {k: v for k, v in src.attrs(n).items() if k != "fps"}
                    w.add(n, src.features(n), trans=src.trans(n), betas=src.betas(n), split=split, fps=fps, **a)
            w.finish(stats_over="train")
    return path


def train_model(
    model: str, store: Path, out_dir: Path, minutes: float | None, fraction: float | None, seed: int, extra: list[str]
) -> tuple[Path, int]:
    """Train one fold's model; returns its last checkpoint and the steps it reached. ``fraction``:
    that fraction of the recipe's iterations, the lr schedule's constant part scaled with them."""
    overrides = [*budget_run_overrides(store, out_dir, minutes, seed, None), *extra]
    path = ROOT / "configs" / "cmu_smpl" / f"{model}.yaml"
    if fraction is not None:
        recipe = load_config(path)
        overrides += [
            f"optim.iterations={round(recipe.optim.iterations * fraction)}",
            f"schedule.constant_steps={round(recipe.schedule.constant_steps * fraction)}",
        ]
    config = load_config(path, overrides)
    result = train(config)
    return out_dir / "last.pt", int(result.step)


def score(predictors: dict[str, object], data) -> dict[str, dict[int, float]]:
    protocol = get_protocol("all")
    results = evaluate_predictors(list(predictors.values()), data, protocol)
    return {label: {h: r.value("average", "mpjpe_mm", h) for h in HORIZONS_MS} for label, r in zip(predictors, results)}


def table(title: str, rows: dict[str, dict[int, float]]) -> str:
    """Markdown: MPJPE (ratio to zero-velocity) per horizon, and where a row fails to beat both
    zero-velocity and constant velocity."""
    zero, const = rows["zero_velocity"], rows["constant_velocity"]
    head = "| model | " + " | ".join(f"{h} ms" for h in HORIZONS_MS) + " | beats zero-velocity and constant velocity |"
    lines = [
        f"**{title}** (MPJPE mm (ratio to zero-velocity), mean over actions)",
        "",
        head,
        "|---" * (len(HORIZONS_MS) + 2) + "|",
    ]
    for label, row in rows.items():
        misses = [str(h) for h in HORIZONS_MS if not row[h] < min(zero[h], const[h])]
        beats = "-" if label in BASELINES else ("every horizon" if not misses else "no: " + ", ".join(misses))
        lines.append(
            f"| {label} | "
            + " | ".join(f"{row[h]:.1f} ({row[h] / zero[h]:.2f})" for h in HORIZONS_MS)
            + f" | {beats} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--minutes",
        type=float,
        default=None,
        help="wall-clock budget per model and fold (default: the recipe's step count)",
    )
    ap.add_argument(
        "--step-fraction",
        type=float,
        default=None,
        help="that fraction of each recipe's iterations (its schedule scaled)",
    )
    ap.add_argument("--tag", default="", help="a name for this variant, in the trained models' rows")
    ap.add_argument("--models", default="dct_mlp,martinez")
    ap.add_argument("--sources", default=",".join(SOURCE_GROUPS), help="which sources to leave out in turn")
    ap.add_argument("--store", type=Path, default=CMU_SMPL)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "generalization")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting of every model's config (repeatable)",
    )
    ap.add_argument(
        "--models-from",
        type=Path,
        default=None,
        help="score the fold models an earlier run left in this --out (<source>/<model>/last.pt), not train them",
    )
    ap.add_argument(
        "--checkpoint",
        action="append",
        type=Path,
        default=[],
        help="also score this trained checkpoint beside the bundled ones (repeatable)",
    )
    ap.add_argument("--no-bundled", action="store_true", help="skip the bundled checkpoints")
    ap.add_argument("--no-video", action="store_true", help="skip the table on the bundled video sample")
    ap.add_argument(
        "--slow",
        type=float,
        default=0.5,
        help="also score each left-out source played at this speed (0: not)",
    )
    ap.add_argument(
        "--shared",
        type=Path,
        default=ROOT.parent / "shared" / "data" / "cmu-li2018",
        help="the li2018 folder the bundled sample was built from (--slow rebuilds it from the 120 Hz takes)",
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    models = [m for m in args.models.split(",") if m]
    settings = {
        k: str(v) if isinstance(v, Path) else [str(x) for x in v] if isinstance(v, list) else v
        for k, v in vars(args).items()
    }
    atomic_write_text(args.out / "config.yaml", yaml.safe_dump(settings, sort_keys=False))
    results: dict[str, dict] = {}
    budget = (
        f"--minutes {args.minutes:g}"
        if args.minutes
        else f"--step-fraction {args.step_fraction:g}"
        if args.step_fraction
        else "the recipes' step counts"
    )
    variant = f", {args.tag}" if args.tag else ""
    md = [
        f"`benchmarks/bench_generalization.py` ({budget}{variant}; {' '.join(args.set) or 'the recipes as they are'}; "
        f"{time.strftime('%Y-%m-%d')}, {torch.get_num_threads()} threads)",
        "",
    ]
    trained: dict[str, Path] = {}
    paths = {f"bundled {m}": bundled_checkpoint(m) for m in (() if args.no_bundled else ("dct_mlp", "martinez"))}
    paths.update({str(c): c for c in args.checkpoint})
    checkpoints = {label: Predictor.load(c, device="cpu") for label, c in paths.items()}
    slow_sample = None
    if args.slow and not args.shared.is_dir():
        print(f"warning: {args.shared}: no such folder, the half-speed tables left out (--shared)", flush=True)
    elif args.slow:
        # Rebuilt from the takes' 120 Hz at fps / slow and read at fps: a slower performer, every
        # frame a sample of the capture (no interpolated steps for a model to recognise).
        with Store(args.store) as src:
            fps = src.fps
        slow_sample = args.out / "sample_slow.h5"
        build_sample(args.shared, slow_sample, fps=fps / args.slow, progress=False)
    for left_out in [s for s in args.sources.split(",") if s]:
        t0 = time.perf_counter()
        store = fold_store(args.store, left_out, args.out / f"fold_{left_out}.h5")
        data = load_eval_data(store, "test")
        predictors = {
            b: baseline_predictor(b, data) for b in BASELINES
        }  # damped_velocity: fitted on the fold's train split
        for m in models:
            if args.models_from:
                ckpt = args.models_from / left_out / m / "last.pt"
                steps = int(load_checkpoint(ckpt)["step"])
            else:
                ckpt, steps = train_model(
                    m, store, args.out / left_out / m, args.minutes, args.step_fraction, args.seed, args.set
                )
            label = f"{m}{variant} (without {left_out}, {steps} steps)"
            predictors[label] = Predictor.load(ckpt, device="cpu")
            trained[label] = ckpt
        predictors.update(checkpoints)
        rows = score(predictors, data)
        results[left_out] = rows
        block = table(f"left out: {left_out} ({len(data.sequences)} sequences, {time.perf_counter() - t0:.0f} s)", rows)
        if slow_sample is not None:
            # The same predictors: the slow store has the fold's rate, and damped_velocity stays
            # fitted on the fold's train split at normal speed.
            slow = load_eval_data(fold_store(slow_sample, left_out, args.out / f"fold_{left_out}_slow.h5", data.fps))
            results[f"{left_out} at {args.slow:g}x"] = rows = score(predictors, slow)
            block += "\n\n" + table(f"left out: {left_out}, played at {args.slow:g}x speed", rows)
        print(block + "\n", flush=True)
        md += [block, ""]
        atomic_write_text(args.out / "results.json", json.dumps(results, indent=1) + "\n")
    if not args.no_video:
        data = load_eval_data(VIDEO_SMPL, "test")
        predictors = {b: baseline_predictor(b, data, fitted_on=args.store) for b in BASELINES}
        predictors.update({label: Predictor.load(ckpt, device="cpu") for label, ckpt in trained.items()})
        predictors.update(checkpoints)
        rows = score(predictors, data)
        results["video"] = rows
        block = table(
            f"the video sample ({VIDEO_SMPL.name}: {len(data.sequences)} clips fitted from real videos, outside every "
            "fold)",
            rows,
        )
        print(block + "\n", flush=True)
        md += [block, ""]
        atomic_write_text(args.out / "results.json", json.dumps(results, indent=1) + "\n")
    atomic_write_text(args.out / "results.md", "\n".join(md) + "\n")
    print(f"wrote {args.out / 'results.md'}")


if __name__ == "__main__":
    try:
        main()
    except InputError as e:  # a missing or damaged --checkpoint / --models-from file: one line
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
