"""Speed of ``shapecast live`` and of the streaming API, on this machine.

    .venv/bin/python benchmarks/bench_live.py [--input ../shared/data/video/pose_1.mp4] [--repeats 1]
        [--bodies skeleton] [--views 1,2] [--ahead 0,1] [--cold-repeats 1] [--json out.json]

0. The cold start: a fresh ``python`` process running ``run_live`` (the defaults of ``shapecast
   live``) on the input, from the process's start to its first forecast (the first frame written
   with a forecast ghost; target <= 5 s), first with an empty numba cache (a machine's first run:
   the kernels compile), then ``--cold-repeats`` times with the cache it left (every later
   start), and the first start on a machine set up by ``make`` (``shapecast prepare`` compiled the
   kernels ahead); with each, when each stage of the start began (``run_live``'s ``on_status``).
   The numba caches of these rows are temporary ``NUMBA_CACHE_DIR``s: the package's is left alone.
1. The live pipeline (``run_live``: reader thread, MediaPipe, causal fit, streaming forecast,
   drawing, encoding) on the input played in real time, as if a camera: frames processed per second
   of the run, frames dropped, and the latency from a frame's arrival to its forecast (median, p95;
   target p95 <= 100 ms); ``--ahead``: the next frame's landmarks found on a thread while this one
   is fitted (1, the default of ``shapecast live``) or each frame's in turn (0, ``--no-detect-ahead``).
   The first run ("cold") pays the process's one-off costs, as every ``shapecast live`` command
   does; the others ("warm") are what a long-running process (an app embedding ``run_live``) gets.
2. The streaming API alone (``Forecaster``) on a bundled test clip streamed at 30 fps into each
   bundled model (25 fps): the cost of one ``push`` and of ``push`` + ``forecast(25)`` per frame
   (median, p95; target median <= 1 ms), after the buffer is full; and the Forecaster's making,
   which in the process's first loads its compiled kernels from numba's cache (or compiles them:
   the first run on a machine, or after forecast/steps_numba.py changes).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "video" / "pose_1.mp4"


# The child of a cold-start row: T0 is the parent's clock just before it started the process.
_COLD_START = """
import json, math, os, sys, time
t0 = float(os.environ["SHAPECAST_BENCH_T0"])
stages, frames = {}, []
from shapecast.tasks.live import LiveConfig, run_live
res = run_live(
    sys.argv[1],
    sys.argv[2],
    LiveConfig(max_seconds=2.0),
    on_frame=lambda processed, dropped: frames.append(time.time() - t0),
    on_status=lambda text: stages.setdefault(text, time.time() - t0),
)
first = next(i for i, t in enumerate(res.forecast_from_s) if math.isfinite(t))
print(json.dumps({"first_forecast_s": frames[first], "stages_s": stages}))
"""


def cold_start_rows(path: Path, repeats: int) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as prepared:
        for run in ["empty numba cache"] + ["warm numba cache"] * repeats:
            rows.append({"run": run, **_cold_start(path, cache)})
        # A machine set up by `make` (or `shapecast prepare` after a pip install): the kernels compiled
        # ahead of the first start.
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "shapecast", "prepare"],
            env={**os.environ, "NUMBA_CACHE_DIR": prepared},
            capture_output=True,
            check=True,
        )
        prepare_s = time.perf_counter() - t0
        rows.append(
            {"run": f"first start after `shapecast prepare` ({prepare_s:.0f} s)", **_cold_start(path, prepared)}
        )
    return rows


def _cold_start(path: Path, numba_cache: str) -> dict:
    """One fresh process's run_live with this numba cache -> its first forecast's and stages' times."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": numba_cache, "SHAPECAST_BENCH_T0": repr(time.time())}
        out = subprocess.run(
            [sys.executable, "-c", _COLD_START, str(path), str(Path(tmp) / "cold.mp4")],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def live_rows(path: Path, bodies: list[str], views: list[int], repeats: int, ahead: list[int] = (1,)) -> list[dict]:
    from shapecast.tasks.live import LiveConfig, run_live

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "live.mp4"
        # The process's first run pays one-off costs (first torch / numba calls, lazy imports) that
        # a `shapecast live` from the command line always pays: reported as its own row, "cold".
        cold = LiveConfig(body=bodies[0], mirror_view=views[0] == 2, detect_ahead=bool(ahead[0]))
        rows.append({**_live_row(run_live(path, out, cold), bodies[0], views[0]), "ahead": ahead[0], "run": "cold"})
        for body in bodies:
            for n_views in views:
                for _ in range(repeats):
                    for a in ahead:  # interleaved: each pair sees the same load
                        res = run_live(path, out, LiveConfig(body=body, mirror_view=n_views == 2, detect_ahead=bool(a)))
                        rows.append({**_live_row(res, body, n_views), "ahead": a, "run": "warm"})
    return rows


def _live_row(res, body: str, views: int) -> dict:
    lat = res.latency_ms
    return {
        "body": body,
        "views": views,
        "read": res.read,
        "processed": res.processed,
        "dropped": res.dropped,
        "frames_per_s": res.frames_per_s,
        "latency_median_ms": float(np.median(lat)),
        "latency_p95_ms": float(np.percentile(lat, 95)),
        "wall_s": res.wall_s,
        "end": res.end_reason,
        "stage_median_ms": res.stage_ms,
    }


def stream_rows(frames: int, progress, backends: list[str]) -> list[dict]:
    from shapecast import Forecaster
    from shapecast.data.resample import resample
    from shapecast.data.store import Store
    from shapecast.forecast.predictor import Predictor, bundled_checkpoint
    from shapecast.sample_data import CMU_SMPL

    with Store(CMU_SMPL) as store:
        name = max(store.sequence_names("test"), key=store.num_frames)
        clip = resample(store.motion(name), 30.0)
    rows = []
    torch.set_num_threads(1)
    for model, backend in [(m, b) for m in ("dct_mlp", "martinez") for b in backends]:
        predictor = Predictor.load(bundled_checkpoint(model), device="cpu")
        t0 = time.perf_counter()
        f = Forecaster(
            predictor, input_fps=clip.fps, backend=backend
        )  # the process's first loads (or compiles) the kernels
        make_s = time.perf_counter() - t0
        push_ms, both_ms = [], []
        task = progress.add_task(f"stream {model} {backend}", total=frames)
        for k in range(frames):
            i = k % clip.num_frames
            t0 = time.perf_counter()
            f.push(clip.poses[i], trans=clip.trans[i], betas=clip.betas)
            t1 = time.perf_counter()
            if f.ready:
                f.forecast(25)
                push_ms.append(1000 * (t1 - t0))
                both_ms.append(1000 * (time.perf_counter() - t0))
            progress.advance(task)
        rows.append(
            {
                "model": model,
                "backend": backend,
                "frames": len(both_ms),
                "push_median_ms": float(np.median(push_ms)),
                "push_forecast_median_ms": float(np.median(both_ms)),
                "push_forecast_p95_ms": float(np.percentile(both_ms, 95)),
                "make_s": make_s,
                "export_s": sum(
                    getattr(f.network, "export_s", {}).values()
                ),  # onnx: the first forecast exports the network
            }
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--input", type=Path, default=DEFAULT)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument(
        "--bodies",
        default="skeleton",
        help="right panels to run live with: skeleton, mannequin or both (comma-separated)",
    )
    ap.add_argument(
        "--views",
        default="1,2",
        help="MediaPipe views to run live with: 1 (the default of shapecast live), 2 (--mirror-view) or both",
    )
    ap.add_argument(
        "--ahead",
        default="0,1",
        help="live with the next frame's landmarks found on a thread: 1 (--detect-ahead, the default of shapecast "
        "live), 0 (in turn) or both",
    )
    ap.add_argument(
        "--stream-frames", type=int, default=600, help="frames pushed per model for the streaming API's cost"
    )
    ap.add_argument(
        "--stream-only", action="store_true", help="only the streaming API's cost (no live run, no video needed)"
    )
    ap.add_argument("--backends", default="torch,onnx", help="Forecaster network backends to time: torch, onnx or both")
    ap.add_argument(
        "--cold-repeats",
        type=int,
        default=1,
        help="cold starts with a warm numba cache (after the one with an empty cache); 0: no cold start",
    )
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    from shapecast.progress import progress_bar

    console = Console(width=160)
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus, torch {torch.__version__}"
    cold = [] if args.stream_only or not args.cold_repeats else _cold_table(args, console, machine)
    live = [] if args.stream_only else _live_table(args, console, machine)
    with progress_bar(console=console) as progress:
        stream = stream_rows(args.stream_frames, progress, args.backends.split(","))
    table = Table(
        title="streaming API: one 30 fps frame into a 25 fps bundled model (Forecaster.push, then forecast(25)), "
        "torch 1 thread"
    )
    for col in (
        "model",
        "backend",
        "frames",
        "push median ms",
        "push + forecast median ms (<= 1)",
        "push + forecast p95 ms",
        "Forecaster() s",
        "onnx export s",
    ):
        table.add_column(col, justify="right")
    for r in stream:
        table.add_row(
            r["model"],
            r["backend"],
            str(r["frames"]),
            f"{r['push_median_ms']:.3f}",
            f"{r['push_forecast_median_ms']:.2f}",
            f"{r['push_forecast_p95_ms']:.2f}",
            f"{r['make_s']:.2f}",
            f"{r['export_s']:.1f}",
        )
    console.print(table)
    console.print(
        f"command: {' '.join(sys.argv)}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    if args.json is not None:
        from shapecast.fileio import atomic_write_text

        atomic_write_text(
            args.json,
            json.dumps(
                {"command": " ".join(sys.argv), "machine": machine, "cold_start": cold, "live": live, "stream": stream},
                indent=1,
            ),
        )
    return 0


def _cold_table(args, console, machine: str) -> list[dict]:
    from rich.table import Table

    if not args.input.is_file():
        print(f"input video not found: {args.input}", file=sys.stderr)
        raise SystemExit(2)
    rows = cold_start_rows(args.input, args.cold_repeats)
    table = Table(
        title=f"cold start of run_live on {args.input.name}: a fresh process to its first forecast; {machine}"
    )
    stages = ("loading the model", "starting MediaPipe", "warming the kernels (a first run compiles them)")
    for col in ("run", "first forecast s (<= 5)", *(f"{s} from s" for s in stages)):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            r["run"],
            f"{r['first_forecast_s']:.2f}",
            *(f"{r['stages_s'][s]:.2f}" if s in r["stages_s"] else "-" for s in stages),
        )
    console.print(table)
    return rows


def _live_table(args, console, machine: str) -> list[dict]:
    from rich.table import Table

    from shapecast.video.frames import probe_video

    if not args.input.is_file():
        print(f"input video not found: {args.input}", file=sys.stderr)
        raise SystemExit(2)
    info = probe_video(args.input)
    live = live_rows(
        args.input,
        args.bodies.split(","),
        [int(v) for v in args.views.split(",")],
        args.repeats,
        [int(v) for v in args.ahead.split(",")],
    )
    table = Table(
        title=f"shapecast live on {args.input.name} ({info.width}x{info.height}, {info.fps:g} fps) "
        f"played in real time; {machine}"
    )
    stages = ("wait", "detect", "fit", "forecast", "output")
    for col in (
        "run",
        "right panel",
        "views",
        "ahead",
        "source frames",
        "processed",
        "dropped",
        "frames/s",
        "latency median ms",
        "latency p95 ms (<= 100)",
        *(f"{s} ms" for s in stages),
    ):
        table.add_column(col, justify="right")
    for r in live:
        table.add_row(
            r["run"],
            r["body"],
            str(r["views"]),
            str(r["ahead"]),
            str(r["read"]),
            str(r["processed"]),
            str(r["dropped"]),
            f"{r['frames_per_s']:.1f}",
            f"{r['latency_median_ms']:.0f}",
            f"{r['latency_p95_ms']:.0f}",
            *(f"{r['stage_median_ms'][s]:.0f}" for s in stages),
        )
    console.print(table)
    return live


if __name__ == "__main__":
    raise SystemExit(main())
