"""Closed-loop accuracy of ``shapecast video``: render the mannequin performing bundled test
sequences, run the whole pipeline on the rendered videos, compare with the truth.

    .venv/bin/python benchmarks/bench_video_closed_loop.py [--sequences 8] [--size 448] [--azimuth-deg 30] \\
        [--single-view] [--pose-prior-weight W] [--causal] [--out DIR]

Per sequence (the bundled CMU->SMPL sample store, test split, one clip per action):
- the observed part (``--observed-s``) is rendered by the rendering layer (mannequin, its follow
  camera, no labels) and encoded as an .mp4; the pipeline reads that file like any video;
- fit error: MPJPE (mm) of the 22 body joints of the fitted vs the true body after root (pelvis)
  alignment. The fit lives in the camera's axes (turned Y up); the clip's camera is fixed, so one
  rotation per clip (Kabsch over all frames) turns it into the world ("fit MPJPE"). With the
  renderer's known camera orientation instead: "known-cam"; per-frame Procrustes (rotation, scale,
  translation): "PA-MPJPE";
- with ``--causal``, the fit of ``shapecast live`` too (``video.causal_fit``: each frame from past
  frames only): "causal mm" on the same landmarks as the offline fit (the fit alone), "live mm" on
  the landmarks as ``shapecast live`` reads them (MediaPipe frame by frame, the two views combined
  and the labels repaired causally; one view with ``--single-view``), with its ms per frame;
- prediction error: the model's forecast of the next ``--future-s`` from the fitted input and from
  the true input, both against the true future (root-aligned MPJPE, mm) at several horizons.
Prints a table and writes ``closed_loop.json`` / ``closed_loop.md`` (and a PNG plot) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from shapecast.body.smpl import smpl_joints_m
from shapecast.data.store import Store
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.rendering import render_frames
from shapecast.rendering.camera import facing_direction, follow_cameras
from shapecast.tasks.video import VideoConfig, run_video
from shapecast.tasks.video.forecast import video_predictor
from shapecast.threads import torch_threads
from shapecast.video.causal_fit import StreamFit, fit_landmarks_causal, frame_of
from shapecast.video.frames import iter_frames
from shapecast.video.mediapipe_pose import detect_landmarks, detect_landmarks_two_views

SAMPLE = Path(__file__).resolve().parents[1] / "src" / "shapecast" / "sample_data" / "cmu_smpl.h5"
BODY = list(range(22))
HORIZONS_MS = (80, 160, 320, 400, 560, 1000)


def write_mp4(path: Path, frames: np.ndarray, fps: float) -> None:
    import imageio_ffmpeg

    h, w = frames.shape[1:3]
    writer = imageio_ffmpeg.write_frames(
        str(path), (w, h), fps=fps, quality=8, macro_block_size=1, ffmpeg_log_level="error"
    )
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()


def camera_to_world(motion, azimuth_deg: float = 30.0) -> np.ndarray | None:
    """(3, 3) turning the fit's axes (camera x right, y up, z towards the camera) into the world,
    for the camera ``render_frames`` uses for ``motion`` (one orientation per clip, which depends
    only on the body's facing). None if the rendering layer's camera API is not the one expected."""
    facing = facing_direction(rotvec_to_rotmat(torch.as_tensor(motion.poses[:, 0], dtype=torch.float64)).numpy())
    try:
        cams = follow_cameras(
            [np.zeros((2, 3))], [np.zeros((2, 1, 3))], facing, 0.0, (64, 64), motion.fps, azimuth_deg=azimuth_deg
        )
        return cams[0][0].rotation.T @ np.diag([1.0, 1.0, -1.0])
    except (TypeError, IndexError, ValueError):
        return None


def clip_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) rotation R minimising sum |R a - b|^2 over all frames' root-relative joints (Kabsch):
    the fixed camera orientation of the clip, estimated from the data."""
    x = (a - a[:, :1])[:, BODY].reshape(-1, 3)
    y = (b - b[:, :1])[:, BODY].reshape(-1, 3)
    u, _, vt = np.linalg.svd(x.T @ y)
    d = np.sign(np.linalg.det(u @ vt))
    return (u @ np.diag([1.0, 1.0, d]) @ vt).T


def angle_deg(r: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def joints(poses, betas, trans=None) -> np.ndarray:
    t = None if trans is None else torch.as_tensor(trans, dtype=torch.float32)
    return smpl_joints_m(
        torch.as_tensor(poses, dtype=torch.float32), torch.as_tensor(betas, dtype=torch.float32), t
    ).numpy()


def root_aligned_mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, J, 3) x2 -> (T,) mean joint distance after subtracting each frame's pelvis, mm."""
    return 1000 * np.linalg.norm((a - a[:, :1]) - (b - b[:, :1]), axis=-1)[:, BODY].mean(-1)


def procrustes_mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T,) PA-MPJPE: a aligned to b per frame by similarity transform (Umeyama), mm."""
    out = []
    for x, y in zip(a[:, BODY], b[:, BODY]):
        xc, yc = x - x.mean(0), y - y.mean(0)
        u, s, vt = np.linalg.svd(xc.T @ yc)
        d = np.sign(np.linalg.det(u @ vt))
        s[-1] *= d
        u[:, -1] *= d
        r = u @ vt
        scale = s.sum() / (xc**2).sum()
        out.append(1000 * np.linalg.norm(scale * xc @ r - yc, axis=-1).mean())
    return np.array(out)


def fit_mpjpe_mm(poses, betas, ok, true) -> tuple[float, np.ndarray]:
    """Fit MPJPE (mm) of fitted poses (T, 24, 3) on frames ``ok`` against true joints (T, 24, 3),
    after the clip rotation; and that rotation (3, 3)."""
    raw = joints(poses, betas)
    rot = clip_rotation(raw[ok], true[ok])
    return float(root_aligned_mm(raw[ok] @ rot.T, true[ok]).mean()), rot


def live_fit(clip: Path, single_view: bool):
    """``shapecast live``'s bodies for a clip: MediaPipe in video mode frame by frame (both views
    unless ``single_view``), then ``StreamFit``. Returns (poses (T, 24, 3), betas, fitted (T,), fit ms per frame)."""
    info, frames = iter_frames(clip)
    if single_view:
        direct, mirrored = detect_landmarks(frames, info.width, info.height, info.fps), None
    else:
        direct, mirrored = detect_landmarks_two_views(frames, info.width, info.height, info.fps)
    stream = StreamFit(info.width, info.height, info.fps)
    t0 = time.perf_counter()
    with torch_threads(1):
        out = [
            stream.step(frame_of(direct, t), None if mirrored is None else frame_of(mirrored, t))
            for t in range(direct.num_frames)
        ]
    ms = 1000 * (time.perf_counter() - t0) / max(direct.num_frames, 1)
    return np.stack([f.poses for f in out]), out[-1].betas, np.array([f.fitted for f in out]), ms


def pick_sequences(store: Store, n: int, min_frames: int) -> list[str]:
    names = [s for s in store.sequence_names("test") if store.num_frames(s) >= min_frames]
    by_action: dict[str, list[str]] = {}
    for s in names:
        by_action.setdefault(str(store.attrs(s).get("action", s)), []).append(s)
    picked = [v[0] for v in by_action.values()]
    rest = [s for s in names if s not in picked]
    return (picked + rest)[:n]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--store", type=Path, default=SAMPLE)
    ap.add_argument("--sequences", type=int, default=8)
    ap.add_argument("--size", type=int, default=448)
    ap.add_argument("--start-s", type=float, default=0.4, help="skip this much of each sequence")
    ap.add_argument("--observed-s", type=float, default=2.0)
    ap.add_argument("--future-s", type=float, default=1.0)
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--iterations", type=int, default=None, help="fit steps (default: the pipeline's)")
    ap.add_argument(
        "--azimuth-deg",
        type=float,
        default=30.0,
        help="camera position, degrees to the body's left of its facing (negative: its right)",
    )
    ap.add_argument("--single-view", action="store_true", help="MediaPipe on the frames only (no mirror view)")
    ap.add_argument(
        "--pose-prior-weight",
        type=float,
        default=None,
        help="fit's pose-prior weight (default: the pipeline's; 0: off)",
    )
    ap.add_argument(
        "--causal", action="store_true", help="also score the causal fit of shapecast live (columns causal, live)"
    )
    ap.add_argument("--out", type=Path, default=Path("results/video_closed_loop"))
    args = ap.parse_args()
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    console = Console(width=200)
    cfg = VideoConfig(seconds=args.future_s, checkpoint=args.checkpoint)
    if args.iterations is not None:
        cfg.fit.iterations = args.iterations
    if args.pose_prior_weight is not None:
        cfg.fit.w_pose_prior = args.pose_prior_weight
    cfg.mirror_view = not args.single_view
    predictor, note = video_predictor(args.checkpoint)
    if note:
        console.print(f"[yellow]note:[/] {note}")
    rows = []
    with Store(args.store) as store, tempfile.TemporaryDirectory() as tmp, Progress(console=console) as progress:
        fps = float(store.motion(store.sequence_names("test")[0]).fps)
        start, n_obs, n_fut = (int(round(s * fps)) for s in (args.start_s, args.observed_s, args.future_s))
        names = pick_sequences(store, args.sequences, start + n_obs + n_fut)
        task = progress.add_task("closed loop", total=len(names))
        for name in names:
            full = store.motion(name)
            obs = full.slice(start, start + n_obs)
            future = full.slice(start + n_obs, start + n_obs + n_fut)
            t0 = time.perf_counter()
            frames = render_frames(
                obs, None, size=args.size, body="mannequin", labels=False, azimuth_deg=args.azimuth_deg
            )
            render_s = time.perf_counter() - t0
            clip = Path(tmp) / f"{name}.mp4"
            write_mp4(clip, frames, obs.fps)
            res = run_video(clip, None, cfg)
            ok = res.fitted
            raw = joints(res.motion.poses, res.motion.betas)
            true = joints(obs.poses, obs.betas)
            cam_rot = camera_to_world(obs, args.azimuth_deg)
            rot = clip_rotation(raw[ok], true[ok])
            fitted = raw @ rot.T
            fit_mm = root_aligned_mm(fitted[ok], true[ok])
            cam_mm = float("nan") if cam_rot is None else float(root_aligned_mm(raw[ok] @ cam_rot.T, true[ok]).mean())
            cam_gap_deg = float("nan") if cam_rot is None else angle_deg(rot @ cam_rot.T)
            pa_mm = procrustes_mm(fitted[ok], true[ok])
            causal = {}
            if args.causal:
                c = fit_landmarks_causal(res.landmarks)
                live_poses, live_betas, live_ok, live_ms = live_fit(clip, args.single_view)
                causal = {
                    "causal_fit_mpjpe_mm": fit_mpjpe_mm(c.poses, c.betas, c.fitted, true)[0]
                    if c.fitted.any()
                    else float("nan"),
                    "live_fit_mpjpe_mm": fit_mpjpe_mm(live_poses, live_betas, live_ok, true)[0]
                    if live_ok.any()
                    else float("nan"),
                    "live_fitted_frames": int(live_ok.sum()),
                    "live_fit_ms_per_frame": live_ms,
                }
            # Forecasts: from the fit (rotated into the world) and from the truth, vs the true future.
            pred_fit = joints(res.pred_poses, res.motion.betas) @ rot.T
            pred_true = predictor.predict(obs, n_fut)
            pred_true_j = joints(pred_true.poses[pred_true.predicted_from :], obs.betas)
            fut_j = joints(future.poses, future.betas)
            k = min(len(pred_fit), len(fut_j))
            err_fit = root_aligned_mm(pred_fit[:k], fut_j[:k])
            err_true = root_aligned_mm(pred_true_j[:k], fut_j[:k])
            hz = {
                ms: int(round(ms / 1000 * pred_true.fps)) - 1
                for ms in HORIZONS_MS
                if round(ms / 1000 * pred_true.fps) <= k
            }
            rows.append(
                {
                    "sequence": name,
                    "action": str(store.attrs(name).get("action", "")),
                    "frames": int(obs.num_frames),
                    "fitted_frames": int(ok.sum()),
                    "fit_mpjpe_mm": float(fit_mm.mean()),
                    "fit_pa_mpjpe_mm": float(pa_mm.mean()),
                    "fit_mpjpe_known_camera_mm": cam_mm,
                    "camera_vs_clip_rotation_deg": cam_gap_deg,
                    "pred_from_fit_mm": {ms: float(err_fit[i]) for ms, i in hz.items()},
                    "pred_from_true_mm": {ms: float(err_true[i]) for ms, i in hz.items()},
                    "render_s": render_s,
                    "pipeline_s": res.timings_s,
                    **causal,
                }
            )
            progress.advance(task)
    table = Table(
        title=f"closed loop: {len(rows)} bundled test sequences, {args.observed_s:g} s observed, {args.size}px, "
        f"{predictor!r}"
    )
    causal_cols = ("causal mm", "live mm", "live ms/frame") if args.causal else ()
    for col in (
        "sequence",
        "fitted",
        "fit MPJPE mm",
        "known-cam mm",
        "PA-MPJPE mm",
        *causal_cols,
        *(f"pred {ms} ms fit/true" for ms in HORIZONS_MS),
    ):
        table.add_column(col, justify="right")
    causal_keys = ("causal_fit_mpjpe_mm", "live_fit_mpjpe_mm", "live_fit_ms_per_frame") if args.causal else ()
    for r in rows:
        table.add_row(
            r["sequence"],
            f"{r['fitted_frames']}/{r['frames']}",
            f"{r['fit_mpjpe_mm']:.1f}",
            f"{r['fit_mpjpe_known_camera_mm']:.1f}",
            f"{r['fit_pa_mpjpe_mm']:.1f}",
            *(f"{r[k]:.1f}" for k in causal_keys),
            *(
                f"{r['pred_from_fit_mm'].get(ms, float('nan')):.0f}/{r['pred_from_true_mm'].get(ms, float('nan')):.0f}"
                for ms in HORIZONS_MS
            ),
        )
    mean = lambda key, ms=None: float(np.mean([r[key] if ms is None else r[key].get(ms, np.nan) for r in rows]))  # noqa: E731
    table.add_row(
        "mean",
        f"{sum(r['fitted_frames'] for r in rows)}/{sum(r['frames'] for r in rows)}",
        f"{mean('fit_mpjpe_mm'):.1f}",
        f"{mean('fit_mpjpe_known_camera_mm'):.1f}",
        f"{mean('fit_pa_mpjpe_mm'):.1f}",
        *(f"{mean(k):.1f}" for k in causal_keys),
        *(f"{mean('pred_from_fit_mm', ms):.0f}/{mean('pred_from_true_mm', ms):.0f}" for ms in HORIZONS_MS),
    )
    console.print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {
        "command": " ".join(sys.argv),
        "machine": f"{platform.processor() or platform.machine()}, torch {torch.__version__}, threads "
        f"{torch.get_num_threads()}",
        "predictor": repr(predictor),
        "config": cfg.to_dict(),
        "rows": rows,
        "mean_fit_mpjpe_mm": mean("fit_mpjpe_mm"),
        "mean_fit_pa_mpjpe_mm": mean("fit_pa_mpjpe_mm"),
        **({f"mean_{k}": mean(k) for k in causal_keys}),
    }
    (args.out / "closed_loop.json").write_text(json.dumps(summary, indent=1))
    _plot(rows, args.out / "closed_loop.png")
    console.print(f"wrote {args.out / 'closed_loop.json'} and closed_loop.png")
    return 0


def _plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    for key, label, style in (
        ("pred_from_fit_mm", "from fitted input", "-o"),
        ("pred_from_true_mm", "from true input", "--s"),
    ):
        hs = sorted({ms for r in rows for ms in r[key]})
        ax.plot(hs, [np.nanmean([r[key].get(ms, np.nan) for r in rows]) for ms in hs], style, label=label)
    ax.set_xlabel("horizon (ms)")
    ax.set_ylabel("root-aligned MPJPE (mm)")
    ax.set_title("forecast error vs true future (closed loop)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
