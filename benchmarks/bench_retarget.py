"""Speed of the retargeting path: reading BVH / ASF-AMC / CMU text, retargeting, the quality report.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_retarget.py [--shared ../shared/data]

Uses the real CMU files of ../shared (skips what is absent) and prints one table row per step,
frames per second of source motion (120 Hz) and the peak resident memory of the process.
"""

from __future__ import annotations

import argparse
import resource
import time
from functools import partial
from pathlib import Path

from rich.console import Console
from rich.table import Table

from shapecast.data.formats.asfamc import read_asf_amc
from shapecast.data.formats.bvh import read_bvh
from shapecast.data.formats.cmu import read_cmu_rig
from shapecast.retarget.core import retarget
from shapecast.retarget.report import quality_report
from shapecast.retarget.sample import build_sample


def _timed(fn, repeats: int = 3):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    ap.add_argument("--sample", action="store_true", help="also time the whole sample-dataset build")
    args = ap.parse_args()
    d = args.shared
    readers = {
        "CMU text (walking_1, cmu38)": lambda: read_cmu_rig(d / "cmu-li2018/train/walking/walking_1.txt"),
        "ASF/AMC (01_01)": lambda: read_asf_amc(d / "cmu-asfamc/01.asf", d / "cmu-asfamc/01_01.amc"),
        "BVH (01_01, 30-joint rig)": lambda: read_bvh(d / "cmu-bvh/01_01.bvh"),
        "BVH (salsa 60_01, 42-joint rig)": lambda: read_bvh(d / "cmu-bvh/salsa/60_01_scaled.bvh"),
    }
    table = Table(title="retargeting speed (source frames per second, best of 3)")
    for col in ("input", "frames", "read", "retarget", "report"):
        table.add_column(col, justify="right" if col != "input" else "left")
    for label, read in readers.items():
        try:
            t_read, rig = _timed(read)
        except FileNotFoundError:
            continue
        t_ret, (rig, result) = _timed(partial(retarget, rig))
        t_rep, _ = _timed(partial(quality_report, rig, result))
        n = rig.num_frames
        table.add_row(label, str(n), f"{n / t_read:,.0f}", f"{n / t_ret:,.0f}", f"{n / t_rep:,.0f}")
    console = Console()
    console.print(table)
    if args.sample:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            summary = build_sample(d / "cmu-li2018", Path(tmp) / "s.h5", progress=False)
            dt = time.perf_counter() - t0
        frames = sum(summary["frames"].values())
        console.print(f"build-sample: {summary['sequences']} clips, {frames} frames at 25 fps written in {dt:.1f} s")
    console.print(f"peak resident memory: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
