"""End-to-end speed of ``shapecast video`` on a 576x576 clip, per stage, on this machine.

    .venv/bin/python benchmarks/bench_video.py [--input ../shared/data/video/pose_1.mp4] [--repeats 1]

Runs the whole pipeline (decode + MediaPipe, SMPL fit, forecast, right-panel drawing, encoding of
out.mp4 and out.npz) in this process, after one warm-up run that loads the models, and prints
frames/s = input frames / wall time for each right-panel kind. Target: >= 10 frames/s.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import torch

from shapecast.video.frames import probe_video
from shapecast.tasks.video import VideoConfig, run_video

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "video" / "pose_1.mp4"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--input", type=Path, default=DEFAULT)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--bodies", default="skeleton,mannequin")
    ap.add_argument("--iterations", type=int, default=VideoConfig().fit.iterations)
    args = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    if not args.input.is_file():
        print(f"input video not found: {args.input}", file=sys.stderr)
        return 2
    info = probe_video(args.input)
    console = Console(width=160)
    stages = ["landmarks (MediaPipe)", "fit SMPL", "forecast", "render body", "write video"]
    table = Table(title=f"shapecast video on {args.input.name} ({info.width}x{info.height}, {info.fps:g} fps), {platform.machine()}, torch threads {torch.get_num_threads()}")
    for col in ("right panel", "frames", *(f"{s} s" for s in stages), "total s", "frames/s"):
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.mp4"
        run_video(args.input, None, VideoConfig())  # warm-up: model loading, first-call costs
        for body in args.bodies.split(","):
            cfg = VideoConfig(body=body)
            cfg.fit.iterations = args.iterations
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                res = run_video(args.input, out, cfg)
                wall = time.perf_counter() - t0
                t = res.motion.num_frames
                table.add_row(body, str(t), *(f"{res.timings_s.get(s, 0.0):.2f}" for s in stages), f"{wall:.2f}", f"{t / wall:.1f}")
    console.print(table)
    console.print(f"command: {' '.join(sys.argv)}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; cpus {os.cpu_count()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
