"""Rendering speed: frames/s for ground truth beside one prediction (two mannequins, each panel
512 x 512; target >= 30 frames/s) on this CPU, plus the other bodies and the GIF/MP4 encoders.

    .venv/bin/python benchmarks/bench_render.py [--frames 100] [--size 512] [--threads N]

Uses the bundled CMU sample (test.basketball_1) when present, else a synthetic walk. Prints a table;
docs/performance.md ("Rendering") records it.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

SAMPLE = Path(__file__).resolve().parents[1] / "src" / "shapecast" / "sample_data" / "cmu_smpl.h5"


def _motion(frames: int):
    from shapecast.data.motion import Motion

    if SAMPLE.exists():
        from shapecast.data.formats import read_any

        m = read_any(SAMPLE, sequence="test.basketball_1")
        reps = -(-frames // m.num_frames)
        poses = np.concatenate([m.poses] * reps)[:frames]
        trans = np.concatenate([m.trans] * reps)[:frames]
        return Motion(poses, m.betas, trans, m.fps, predicted_from=frames // 2), "CMU test.basketball_1"
    t = np.arange(frames) / 25.0
    poses = np.zeros((frames, 24, 3), np.float32)
    poses[:, 1, 0], poses[:, 2, 0] = 0.5 * np.sin(5 * t), -0.5 * np.sin(5 * t)
    poses[:, 16, 2], poses[:, 17, 2] = -1.2, 1.2
    trans = np.stack([np.zeros_like(t), np.zeros_like(t), 1.1 * t], 1)
    return Motion(poses, np.zeros(10), trans, 25.0, predicted_from=frames // 2), "synthetic walk"


def _held(m):
    """Zero-velocity forecast: the last observed pose held."""
    k = m.predicted_from
    poses = np.concatenate([m.poses[:k], np.repeat(m.poses[k - 1 : k], m.num_frames - k, 0)])
    trans = np.concatenate([m.trans[:k], np.repeat(m.trans[k - 1 : k], m.num_frames - k, 0)])
    return m.replace(poses=poses, trans=trans)


def _smpl_model(folder: Path) -> Path:
    """A synthetic SMPL-format model (6890-vertex sphere) to time the smplx path."""
    import pickle

    rings, segs = 82, 84
    phi = np.pi * np.arange(1, rings + 1) / (rings + 1)
    th = 2 * np.pi * np.arange(segs) / segs
    ring = np.stack(
        [
            np.outer(np.sin(phi), np.cos(th)),
            np.repeat(np.cos(phi)[:, None], segs, 1),
            np.outer(np.sin(phi), np.sin(th)),
        ],
        -1,
    )
    v = np.concatenate([[[0, 1, 0]], ring.reshape(-1, 3), [[0, -1, 0]]]) * [0.25, 0.85, 0.15]
    f = [[0, 1 + (s + 1) % segs, 1 + s] for s in range(segs)]
    for r in range(rings - 1):
        a, b = 1 + r * segs, 1 + (r + 1) * segs
        for s in range(segs):
            s1 = (s + 1) % segs
            f += [[a + s, a + s1, b + s], [a + s1, b + s1, b + s]]
    last, base = len(v) - 1, 1 + (rings - 1) * segs
    f += [[last, base + s, base + (s + 1) % segs] for s in range(segs)]
    parents = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
    # Joints where the mannequin has them; each vertex follows its nearest joint.
    from shapecast.body.mesh import MannequinBody

    joints = MannequinBody().joints(np.zeros((1, 24, 3), np.float32), np.zeros((1, 3), np.float32))[0]
    v = v + [0.0, -0.35, 0.0]
    d2 = ((v[:, None] - joints[None]) ** 2).sum(-1)
    regressor = np.zeros((24, len(v)))
    np.put_along_axis(regressor, np.argsort(d2, axis=0)[:6].T, 1 / 6, axis=1)
    model = {
        "v_template": v,
        "shapedirs": np.zeros((len(v), 3, 10)),
        "posedirs": np.zeros((len(v), 3, 207)),
        "J_regressor": regressor,
        "weights": np.eye(24)[d2.argmin(1)],
        "kintree_table": np.array([[4294967295] + parents[1:], list(range(24))], np.int64),
        "f": np.asarray(f),
    }
    path = folder / "SMPL_NEUTRAL.pkl"
    path.write_bytes(pickle.dumps(model))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--threads", type=int, default=None, help="render threads (default: CPU count)")
    args = ap.parse_args()
    if args.threads:
        os.environ["SHAPECAST_RENDER_THREADS"] = str(args.threads)
    from shapecast.rendering import render_frames
    from shapecast.rendering.loop import render_threads
    from shapecast.rendering.output import write_frames

    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    gt, source = _motion(args.frames)
    preds = {"zero velocity": _held(gt)}
    render_frames(gt, preds, size=64, frames=range(2))  # imports, caches
    table = Table(title=f"shapecast rendering, {args.frames} frames, panels {args.size}x{args.size} ({source})")
    for col in ("case", "panels", "wall s", "frames/s", "CPU s", "CPU ms/frame"):
        table.add_column(col, justify="right" if col != "case" else "left")

    def row(case: str, panels: int, fn) -> np.ndarray:
        # CPU time of this process over all its threads: what the work costs whatever else runs.
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        dt, dc = time.perf_counter() - t, time.process_time() - c
        table.add_row(
            case, str(panels), f"{dt:.2f}", f"{args.frames / dt:.1f}", f"{dc:.2f}", f"{1000 * dc / args.frames:.1f}"
        )
        return out

    frames = row("mannequin GT + 1 prediction (target >= 30 fps)", 2, lambda: render_frames(gt, preds, size=args.size))
    row(
        "mannequin GT + 2 predictions",
        3,
        lambda: render_frames(gt, {**preds, "again": preds["zero velocity"]}, size=args.size),
    )
    row("mannequin overlay", 1, lambda: render_frames(gt, preds, size=args.size, layout="overlay"))
    row("skeleton (SMPL-24) GT + 1 prediction", 2, lambda: render_frames(gt, preds, size=args.size, body="skeleton"))
    with tempfile.TemporaryDirectory() as tmp:
        model = _smpl_model(Path(tmp))
        row(
            "SMPL mesh (smplx, synthetic model) GT + 1",
            2,
            lambda: render_frames(gt, preds, size=args.size, body="smpl", smpl_model=model),
        )
        row("encode GIF (global palette)", 2, lambda: write_frames(frames, Path(tmp) / "b.gif", gt.fps))
        row("encode MP4 (libx264)", 2, lambda: write_frames(frames, Path(tmp) / "b.mp4", gt.fps))
    console = Console()
    console.print(table)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    console.print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores, no GPU; torch "
        f"{torch.__version__}, {torch.get_num_threads()} intra-op threads, {render_threads()} render threads; load "
        f"average {load_start:.1f} at the start, {load:.1f} at the end"
    )


if __name__ == "__main__":
    main()
