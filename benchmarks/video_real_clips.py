"""Both real videos of ../shared/data/video end to end, and the pictures of docs/video.md.

    .venv/bin/python benchmarks/video_real_clips.py [--out docs/media] [--body mannequin] [--seconds 1]

For each clip: ``shapecast video`` (the same ``run_video``) into a temporary out.mp4 / out.npz,
then a table of frames, detections, fitted frames and stage times, and from out.mp4 a strip of
five frames (PNG) and a small animated GIF (every k-th frame, quarter size) in ``--out``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from shapecast.fileio import atomic_path
from shapecast.tasks.video import VideoConfig, run_video

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "video"


def strip(frames: np.ndarray, count: int = 5, scale: int = 2) -> np.ndarray:
    """``count`` frames spread over the clip (the last one predicted), side by side or stacked."""
    idx = np.linspace(0, len(frames) - 1, count).round().astype(int)
    cells = [frames[i][::scale, ::scale] for i in idx]
    portrait = frames.shape[1] > frames.shape[2] * 0.6
    return np.concatenate(cells, axis=1 if portrait else 0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/media"))
    ap.add_argument("--body", default="mannequin")
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--gif-frames", type=int, default=30)
    args = ap.parse_args()
    import imageio.v3 as iio
    from rich.console import Console
    from rich.table import Table

    clips = sorted(SHARED.glob("*.mp4"))
    if not clips:
        print(f"no videos in {SHARED}", file=sys.stderr)
        return 2
    table = Table(title=f"real videos end to end (right panel: {args.body})")
    for col in ("video", "frames", "detected", "fitted", "fitted %", "forecast", "predictor", "stages (s)"):
        table.add_column(col)
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            out = Path(tmp) / f"{clip.stem}.mp4"
            res = run_video(clip, out, VideoConfig(seconds=args.seconds, body=args.body))
            frames = iio.imread(out)
            with atomic_path(args.out / f"video_{clip.stem}_strip.png") as p:
                iio.imwrite(p, strip(frames))
            step = max(1, len(frames) // args.gif_frames)
            with atomic_path(args.out / f"video_{clip.stem}.gif") as p:
                iio.imwrite(p, frames[::step, ::4, ::4], duration=1000 * step / res.motion.fps, loop=0)
            t = res.motion.num_frames
            table.add_row(
                clip.name,
                str(t),
                str(int(res.detected.sum())),
                str(int(res.fitted.sum())),
                f"{100 * res.fitted.mean():.1f}",
                f"{len(res.pred_poses)} @ {res.forecast.fps:g} fps",
                res.predictor,
                ", ".join(f"{k.split()[0]} {v:.1f}" for k, v in res.timings_s.items()),
            )
            for note in res.notes:
                print(f"{clip.name}: note: {note}")
    Console(width=200).print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
