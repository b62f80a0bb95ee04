"""How far a linear extrapolation of the observed motion gets on each source of the bundled sample,
even when fitted to the held-out source itself: a yardstick for the learned models' short horizons.

Each source is left out in turn as in ``bench_generalization.py`` (the same folds, protocol ``all``:
50 + 25 frames at 25 fps, every window 5 frames apart, MPJPE in mm over protocol ``all``'s joints,
root zeroed, mean over actions). Every predictor here works on those joint positions directly:
zero-velocity, constant velocity of the positions (the evaluation's ``constant_velocity`` extrapolates
the rotations), and a linear filter per horizon, the displacement from the last
observed frame as a weighted sum of the last ``--velocities`` frame-to-frame velocities (one weight
per velocity and horizon, shared by every joint and axis), least-squares fitted on every window
(a) of the fold's training split (what a model trained on the fold could have learnt linearly) and
(b) of the left-out source itself (an oracle: the best such filter for that source, fitted on the
windows it is scored on).

    .venv/bin/python benchmarks/bench_linear_bound.py --out runs/linear_bound
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch
import yaml
from bench_generalization import fold_store

from shapecast.evaluation.evaluate import EvalData, load_eval_data
from shapecast.evaluation.protocols import get_protocol
from shapecast.fileio import atomic_write_text
from shapecast.retarget.sample import SOURCE_GROUPS
from shapecast.sample_data import CMU_SMPL

PROTOCOL = get_protocol("all")


def window_joints_m(data: EvalData) -> dict[str, np.ndarray]:
    """{action: (W, 75, J, 3)} the protocol's windows as joint positions (metres, root zeroed,
    ``all``'s MPJPE joints), each with its sequence's betas."""
    rep, out = data.representation, {}
    joints = list(PROTOCOL.mpjpe_joints[rep.skeleton_name])
    for action, wins in PROTOCOL.windows(data.sequences).items():
        per_window = []
        for w in wins:
            x = torch.as_tensor(data.features[w.sequence][w.start : w.start + PROTOCOL.window_frames])[None]
            betas = data.betas.get(w.sequence)
            betas = None if betas is None else torch.as_tensor(betas)[None]
            per_window.append(rep.joints_m(rep.zero_root(x.double(), translation=True), betas=betas)[0, :, joints])
        out[action] = torch.stack(per_window).numpy()
    return out


def velocities_and_targets(windows_m: np.ndarray, count: int, frames: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """windows_m: (W, 75, J, 3) -> the last ``count`` observed velocities (W * J * 3, count), newest
    first, and the displacements from the last observed frame at each predicted frame index in
    ``frames`` (W * J * 3, len(frames))."""
    obs = PROTOCOL.observed_frames
    vel = np.diff(windows_m[:, obs - count - 1 : obs], axis=1)[:, ::-1]  # (W, count, J, 3)
    disp = windows_m[:, [obs + f for f in frames]] - windows_m[:, obs - 1 : obs]
    return vel.transpose(0, 2, 3, 1).reshape(-1, count), disp.transpose(0, 2, 3, 1).reshape(-1, len(frames))


def fit_filter(actions: dict[str, np.ndarray], count: int, frames: list[int]) -> np.ndarray:
    """Least-squares weights (count, len(frames)) over every window of ``actions``."""
    pairs = [velocities_and_targets(w, count, frames) for w in actions.values()]
    vel, disp = np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])
    return np.linalg.lstsq(vel, disp, rcond=None)[0]


def scores_mm(actions: dict[str, np.ndarray], count: int, frames: list[int], weights: dict[str, np.ndarray]) -> dict:
    """{predictor: (len(frames),) MPJPE mm, mean over actions}: zero-velocity, constant velocity and
    each linear filter of ``weights``."""
    out = {}
    per_action: dict[str, list[np.ndarray]] = {}
    for w in actions.values():
        vel, disp = velocities_and_targets(w, count, frames)
        shape = (len(w), w.shape[2], 3, len(frames))
        preds = {
            "zero_velocity": np.zeros_like(disp),
            "constant velocity (joint positions)": vel[:, :1] * (np.asarray(frames) + 1),
            **{name: vel @ a for name, a in weights.items()},
        }
        for name, p in preds.items():
            err = np.linalg.norm((p - disp).reshape(shape), axis=2).mean(axis=(0, 1)) * 1000.0
            per_action.setdefault(name, []).append(err)
    for name, errs in per_action.items():
        out[name] = np.mean(errs, axis=0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--store", type=Path, default=CMU_SMPL)
    ap.add_argument("--sources", default=",".join(SOURCE_GROUPS))
    ap.add_argument("--velocities", type=int, default=8, help="observed velocities the linear filter weighs")
    ap.add_argument("--out", type=Path, default=Path("runs") / "linear_bound")
    args = ap.parse_args()
    if not 1 <= args.velocities < PROTOCOL.observed_frames:
        ap.error(f"--velocities must be in 1 .. {PROTOCOL.observed_frames - 1}")
    torch.set_num_threads(1)
    horizons = PROTOCOL.horizons_ms
    lines = [
        f"`benchmarks/bench_linear_bound.py --velocities {args.velocities}`: MPJPE mm (ratio to "
        "zero-velocity), protocol `all`, mean over actions",
        "",
        "| left out | predictor | " + " | ".join(f"{h:g} ms" for h in horizons) + " |",
        "|---" * (len(horizons) + 2) + "|",
    ]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for source in args.sources.split(","):
            store = fold_store(args.store, source, Path(tmp) / f"fold_{source}.h5")
            train_data, test_data = load_eval_data(store, "train"), load_eval_data(store, "test")
            if abs(test_data.fps - 25.0) > 1e-6:
                ap.error(f"{args.store}: {test_data.fps:g} fps; the folds' windows are protocol all's at 25 fps")
            index = PROTOCOL.horizon_indices(test_data.fps)
            frames = [index[h] for h in horizons]
            train, test = window_joints_m(train_data), window_joints_m(test_data)
            weights = {
                "linear, fitted on the other sources": fit_filter(train, args.velocities, frames),
                "linear, fitted on the left-out source (oracle)": fit_filter(test, args.velocities, frames),
            }
            rows = scores_mm(test, args.velocities, frames, weights)
            results[source] = {name: dict(zip(horizons, map(float, row))) for name, row in rows.items()}
            zero = rows["zero_velocity"]
            for name, row in rows.items():
                cells = " | ".join(f"{v:.1f} ({v / z:.2f})" for v, z in zip(row, zero))
                lines.append(f"| {source} | {name} | {cells} |")
            print(f"left out {source}: {sum(len(w) for w in test.values())} windows scored", flush=True)
    text = "\n".join(lines)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "results.md", text + "\n")
    atomic_write_text(args.out / "results.yaml", yaml.safe_dump(results, sort_keys=False))


if __name__ == "__main__":
    main()
