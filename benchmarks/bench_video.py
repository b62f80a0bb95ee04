"""End-to-end speed of ``shapecast video`` on a 640x480 clip, per stage, on this machine.

    .venv/bin/python benchmarks/bench_video.py [--input ../shared/data/video/pose_1.mp4] [--size 640x480] \\
        [--repeats 1] [--views 1,2]

Makes a ``--size`` copy of the input first (scaled to fit and padded, so the person keeps their
proportions; ffmpeg through imageio-ffmpeg; ``--size native`` keeps the input), then runs the whole
pipeline (decode + MediaPipe, SMPL fit, forecast, right-panel drawing, encoding of out.mp4 and
out.npz) in this process, after one warm-up run that loads the models, and prints per stage the
wall time and this process's CPU time (all its threads), and frames/s = input frames / wall time
for each right-panel kind and number of MediaPipe views (2: the default, 1: ``--no-mirror-view``).
The CPU times are what the work costs whatever else the machine runs;
ffmpeg's own CPU time (decoding, encoding: child processes) is the last column. Lazily drawn
panels count as "render body" in wall time and as "write video" in CPU time.
Targets (issue 14): >= 25 frames/s with the skeleton panel, >= 15 with the mannequin.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from shapecast.tasks.video import VideoConfig, run_video
from shapecast.video.frames import probe_video

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "video" / "pose_1.mp4"
STAGES = ["landmarks (MediaPipe)", "fit SMPL", "forecast", "render body", "write video"]


def resized_copy(src: Path, size: str, folder: Path) -> Path:
    """``src`` scaled to fit ``size`` ("WxH") keeping its aspect ratio, padded to exactly that size."""
    import imageio_ffmpeg

    w, h = (int(v) for v in size.lower().split("x"))
    out = folder / f"{src.stem}_{w}x{h}.mp4"
    fit = f"scale={w}:{h}:force_original_aspect_ratio=decrease,pad={w}:{h}:(ow-iw)/2:(oh-ih)/2"
    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-hide_banner",
        "-loglevel",
        "error",
        "-y",
        "-i",
        str(src),
        "-vf",
        fit,
        "-c:v",
        "libx264",
        "-crf",
        "18",
        "-pix_fmt",
        "yuv420p",
        str(out),
    ]
    subprocess.run(cmd, check=True)
    return out


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--input", type=Path, default=DEFAULT)
    ap.add_argument("--size", default="640x480", help='"WxH" copy of the input to run on, or "native"')
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--bodies", default="skeleton,mannequin")
    ap.add_argument(
        "--views",
        default="1,2",
        help="MediaPipe views: 2 (the default of shapecast video), 1 (--no-mirror-view) or both",
    )
    ap.add_argument("--iterations", type=int, default=VideoConfig().fit.iterations)
    args = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    if not args.input.is_file():
        print(f"input video not found: {args.input}", file=sys.stderr)
        return 2
    console = Console(width=200)
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        clip = args.input if args.size == "native" else resized_copy(args.input, args.size, Path(tmp))
        info = probe_video(clip)
        table = Table(
            title=f"shapecast video on {args.input.name} as {info.width}x{info.height} ({info.fps:g} fps), "
            f"{platform.machine()}, {os.cpu_count()} CPUs"
        )
        for col in (
            "right panel",
            "views",
            "frames",
            *(f"{s} s wall/CPU" for s in STAGES),
            "total s wall/CPU",
            "frames/s",
            "CPU ms/frame",
            "ffmpeg CPU s",
        ):
            table.add_column(col, justify="right")
        out = Path(tmp) / "out.mp4"
        run_video(clip, None, VideoConfig())  # warm-up: model loading, first-call costs
        for body, views in ((b, int(v)) for b in args.bodies.split(",") for v in args.views.split(",")):
            cfg = VideoConfig(body=body, mirror_view=views == 2)
            cfg.fit.iterations = args.iterations
            for _ in range(args.repeats):
                t0, c0, f0 = time.perf_counter(), time.process_time(), _children_cpu_s()
                res = run_video(clip, out, cfg)
                wall, cpu, ffmpeg = time.perf_counter() - t0, time.process_time() - c0, _children_cpu_s() - f0
                t = res.motion.num_frames
                stages = (f"{res.timings_s.get(s, 0.0):.2f} / {res.cpu_s.get(s, 0.0):.2f}" for s in STAGES)
                table.add_row(
                    body,
                    str(views),
                    str(t),
                    *stages,
                    f"{wall:.2f} / {cpu:.2f}",
                    f"{t / wall:.1f}",
                    f"{1000 * cpu / t:.1f}",
                    f"{ffmpeg:.2f}",
                )
    console.print(table)
    console.print(
        f"command: {' '.join(sys.argv)}; torch {torch.__version__}, {torch.get_num_threads()} threads; "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; load average {load_start:.1f} at the start, "
        f"{os.getloadavg()[0]:.1f} at the end"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
