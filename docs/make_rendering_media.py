"""Regenerate the figures of docs/rendering.md from the bundled CMU sample.

    .venv/bin/python docs/make_rendering_media.py [--sequence test.walking_18] [--checkpoint PATH ...]

Ground truth: the sequence's first 100 frames at 25 fps, 50 observed (2 s) + 50 to predict (2 s).
Predictions: the given checkpoints (``shapecast.Predictor.load``), else the bundled SMPL ones in
src/shapecast/checkpoints/; baselines (zero velocity, then constant velocity) fill up to two models. Writes
docs/media/rendering_compare.gif, docs/media/rendering_strip.png and a JSON of what was used.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "src" / "shapecast" / "sample_data" / "cmu_smpl.h5"
MEDIA = ROOT / "docs" / "media"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", default="test.walking_18")
    ap.add_argument("--checkpoint", action="append", type=Path, default=None)
    ap.add_argument("--observed", type=int, default=50)
    ap.add_argument("--predicted", type=int, default=50)
    args = ap.parse_args()

    from shapecast.data.formats import read_any
    from shapecast.fileio import atomic_write_text
    from shapecast.forecast.predictor import Predictor
    from shapecast.rendering import render_comparison, render_strip

    motion = read_any(SAMPLE, sequence=args.sequence)
    total = args.observed + args.predicted
    gt = motion.slice(0, total).replace(predicted_from=args.observed)
    past = motion.slice(0, args.observed).replace(predicted_from=None)
    checkpoints = (
        args.checkpoint
        or [c for c in sorted((ROOT / "src" / "shapecast" / "checkpoints").glob("*.pt")) if "smpl" in c.name][:2]
    )
    predictors, used_by = {}, {}
    for c in checkpoints:
        p = Predictor.load(c, device="cpu")
        predictors[p.model_name] = p
        used_by[p.model_name] = (
            str(Path(c).resolve().relative_to(ROOT)) if Path(c).resolve().is_relative_to(ROOT) else str(c)
        )
    for name in ("zero_velocity", "constant_velocity"):  # baselines fill up to two models
        if len(predictors) < 2:
            predictors[name] = Predictor.from_model(
                name, representation="smpl72", fps=gt.fps, past_frames=args.observed
            )
            used_by[name] = "baseline (no training)"
    # Models trained with action labels (e.g. the bundled martinez) are told the clip's action.
    preds = {
        name.replace("_", " "): p.predict(past, frames=args.predicted, action=motion.action if p.actions else None)
        for name, p in predictors.items()
    }
    MEDIA.mkdir(parents=True, exist_ok=True)
    render_comparison(gt, preds, MEDIA / "rendering_compare.gif", size=320, antialias=2)
    render_strip(gt, preds, MEDIA / "rendering_strip.png", size=224)
    used = {
        "sequence": args.sequence,
        "source": str(SAMPLE.relative_to(ROOT)),
        "fps": gt.fps,
        "observed_frames": args.observed,
        "predicted_frames": args.predicted,
        "predictions": {name.replace("_", " "): src for name, src in used_by.items()},
        "command": "python docs/make_rendering_media.py "
        + " ".join(f"--checkpoint {c}" for c in (args.checkpoint or [])),
    }
    atomic_write_text(MEDIA / "rendering_media.json", json.dumps(used, indent=2) + "\n")
    print(json.dumps(used, indent=2))


if __name__ == "__main__":
    main()
