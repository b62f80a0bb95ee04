"""Data throughput: packing AMASS-like files and sampling training windows.

    .venv/bin/python benchmarks/bench_data.py [--minutes 60] [--batch 256] [--workdir DIR]

Writes ``--minutes`` of synthetic 120 Hz SMPL-H AMASS-style ``.npz`` files (30 s each, float64
like AMASS), packs them with ``shapecast.data.packing.pack`` under several settings (frames/s =
source frames read per second, end to end: read, validate, resample, compress, write), then
draws batches of windows (50 past + 25 future frames) from the packed 25 fps store.
Targets on the project's 2-core CPU: packing >= 100k frames/s, sampling >= 20k windows/s.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.progress import track
from rich.table import Table

from shapecast.data.packing import pack
from shapecast.data.windows import WindowBatchSampler, WindowDataset

SECONDS_PER_FILE = 30
FPS = 120


def write_synthetic_amass(root: Path, minutes: float, seed: int = 0) -> int:
    """AMASS-like tree root/<dataset>/<subject>/<clip>_poses.npz; returns the number of frames."""
    rng = np.random.default_rng(seed)
    n_files = max(1, round(minutes * 60 / SECONDS_PER_FILE))
    frames = SECONDS_PER_FILE * FPS
    datasets = ("ACCAD", "CMU", "KIT", "BMLrub")
    t = np.arange(frames)[:, None] / FPS
    for i in track(range(n_files), description="writing synthetic AMASS", transient=True):
        phase = rng.uniform(0, 2 * np.pi, 156)
        amp = rng.uniform(0.05, 0.6, 156)
        poses = amp * np.sin(2 * np.pi * 1.1 * t + phase) + rng.normal(0, 0.01, (frames, 156))
        path = root / datasets[i % 4] / f"subject{i % 7:02d}" / f"clip{i:04d}_poses.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            path,
            poses=poses,
            trans=np.cumsum(rng.normal(0, 0.01, (frames, 3)), 0),
            betas=rng.normal(0, 1, 16),
            mocap_framerate=np.float64(FPS),
            gender=np.array("female"),
            dmpls=np.zeros((frames, 8)),
        )
    return n_files * frames


def bench_pack(src: Path, out: Path, fps: float | None, compression: str) -> tuple[float, int, int]:
    t0 = time.perf_counter()
    report = pack("amass", src, out, fps=fps, compression=compression, progress=False)
    return time.perf_counter() - t0, report.source_frames, report.frames


def bench_pack_memory(src: Path, out: Path) -> float:
    """Peak numpy/Python heap (MiB) while packing: streaming keeps it at about one sequence."""
    tracemalloc.start()
    pack("amass", src, out, fps=25.0, progress=False)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def bench_windows(store: Path, batch: int, subsample: str, steps: int) -> float:
    ds = WindowDataset(store, "train", 50, 25, subsample=subsample)
    sampler = WindowBatchSampler(ds, batch, seed=0)
    sampler.batch(0)  # warm-up
    t0 = time.perf_counter()
    for step in range(1, steps + 1):
        b = sampler.batch(step)
    assert b["past"].shape == (batch, 50, 72)
    return steps * batch / (time.perf_counter() - t0)


def bench_items(store: Path, n: int) -> float:
    ds = WindowDataset(store, "train", 50, 25, subsample="window-2")
    t0 = time.perf_counter()
    for i in range(n):
        ds[i]
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--workdir", type=Path, default=None)
    args = ap.parse_args()
    console = Console()
    work = Path(tempfile.mkdtemp(prefix="shapecast-bench-", dir=args.workdir))
    try:
        src = work / "amass"
        total = write_synthetic_amass(src, args.minutes)
        table = Table(title=f"shapecast data benchmarks ({args.minutes:g} min of 120 Hz SMPL-H, {total} frames)")
        for col in ("measurement", "setting", "result", "target"):
            table.add_column(col)
        for fps, comp, label in (
            (25.0, "none", "-> 25 fps (SO(3) slerp), default"),
            (30.0, "none", "-> 30 fps (every 4th)"),
            (25.0, "lzf", "-> 25 fps, lzf"),
            (25.0, "gzip", "-> 25 fps, gzip"),
            (120.0, "none", "120 fps kept"),
        ):
            seconds, src_frames, _ = bench_pack(src, work / "store.h5", fps, comp)
            size = (work / "store.h5").stat().st_size / 2**20
            table.add_row(
                "pack amass",
                label,
                f"{src_frames / seconds:,.0f} frames/s ({seconds:.2f} s, {size:.0f} MiB)",
                ">= 100k",
            )
            if fps == 25.0 and comp == "none":
                shutil.copy(work / "store.h5", work / "store25.h5")
        raw_mib = sum(p.stat().st_size for p in src.rglob("*.npz")) / 2**20
        peak = bench_pack_memory(src, work / "store_mem.h5")
        table.add_row(
            "pack amass memory", f"peak heap while packing {raw_mib:.0f} MiB of npz", f"{peak:.1f} MiB", "one sequence"
        )
        for subsample in ("none", "window-2"):
            rate = bench_windows(work / "store25.h5", args.batch, subsample, args.steps)
            table.add_row(
                "window batches", f"batch {args.batch}, 50+25 frames, {subsample}", f"{rate:,.0f} windows/s", ">= 20k"
            )
        table.add_row(
            "window items",
            "Dataset[i] one by one, window-2",
            f"{bench_items(work / 'store25.h5', 2000):,.0f} windows/s",
            "-",
        )
        console.print(table)
        console.print(
            f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}, "
            f"threads {torch.get_num_threads()}"
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
