"""How noisy the video pipeline's poses are, as the forecaster sees them: the level for
``data.observed_noise_deg`` (docs/models.md, "Robust inputs and augmentation").

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/video_noise_level.py [--sequences 8]

The closed loop of ``benchmarks/bench_video_closed_loop.py`` (bundled test clips rendered as the
mannequin, run through ``shapecast video``'s fit), then both the fitted and the true poses brought
to the canonical form a model reads (``canonical_smpl_poses``; the fit's root turned into the
world by the clip's rotation), and per body joint (1-21) and frame at the model's rate:

- step error: the angle of (true step)^-1 (fitted step), each step R_{t-1}^T R_t: what a
  velocity read off the last two observed frames gets wrong;
- white-noise level: the RMS angle of independent per-frame rotations that give that step
  error (step error / sqrt 2);
- offset: the angle of R_true^T R_fit averaged over the clip (a constant posture error, which
  relative inputs mostly take out).

Prints the medians over joints and the means over clips.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_video_closed_loop import SAMPLE, clip_rotation, joints, pick_sequences, write_mp4  # noqa: E402

from shapecast.data.store import Store  # noqa: E402
from shapecast.geometry.rotations import (
    quat_conjugate,
    quat_product,
    quat_to_rotvec,
    rotmat_to_rotvec,
    rotvec_to_quat,
    rotvec_to_rotmat,
)  # noqa: E402
from shapecast.rendering import render_frames  # noqa: E402
from shapecast.retarget.core import canonical_smpl_poses  # noqa: E402
from shapecast.tasks.video import VideoConfig, run_video  # noqa: E402

BODY_JOINTS = list(range(1, 22))


def relative_angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a, b (..., 3) axis-angle -> (...) the angle of a^-1 b in degrees."""
    return torch.rad2deg(
        quat_to_rotvec(quat_product(quat_conjugate(rotvec_to_quat(a)), rotvec_to_quat(b))).norm(dim=-1)
    )


def steps(poses: torch.Tensor) -> torch.Tensor:
    """(T, 24, 3) -> (T - 1, 24, 3) each frame's step from the one before, R_{t-1}^T R_t."""
    q = rotvec_to_quat(poses)
    return quat_to_rotvec(quat_product(quat_conjugate(q[:-1]), q[1:]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=8)
    ap.add_argument("--size", type=int, default=448)
    ap.add_argument("--observed-s", type=float, default=2.0)
    ap.add_argument("--start-s", type=float, default=0.4)
    args = ap.parse_args()
    cfg = VideoConfig(seconds=0.2)
    rows = []
    with Store(SAMPLE) as store, tempfile.TemporaryDirectory() as tmp:
        fps = float(store.fps)
        start, n_obs = int(round(args.start_s * fps)), int(round(args.observed_s * fps))
        for name in pick_sequences(store, args.sequences, start + n_obs):
            obs = store.motion(name).slice(start, start + n_obs)
            clip = Path(tmp) / f"{name}.mp4"
            write_mp4(clip, render_frames(obs, None, size=args.size, body="mannequin", labels=False), obs.fps)
            res = run_video(clip, None, cfg)
            ok = np.asarray(res.fitted)
            fit = torch.as_tensor(res.motion.poses, dtype=torch.float32).clone()
            rot = torch.as_tensor(
                clip_rotation(joints(res.motion.poses, res.motion.betas)[ok], joints(obs.poses, obs.betas)[ok]),
                dtype=torch.float32,
            )
            fit[:, 0] = rotmat_to_rotvec(rot @ rotvec_to_rotmat(fit[:, 0]))
            true = torch.as_tensor(obs.poses, dtype=torch.float32)
            k = min(len(fit), len(true))
            fit, true = (canonical_smpl_poses(x[None, :k])[0].double() for x in (fit, true))
            step_err = relative_angle_deg(steps(true), steps(fit))[:, BODY_JOINTS]  # (T - 1, 21)
            offset = relative_angle_deg(true, fit)[:, BODY_JOINTS].mean(0)  # (21,)
            rms = step_err.square().mean(0).sqrt()
            rows.append((name, float(rms.median()), float(rms.median()) / np.sqrt(2), float(offset.median())))
            print(
                f"{name}: step error RMS {rows[-1][1]:.2f} deg (white-noise level {rows[-1][2]:.2f} deg), offset "
                f"{rows[-1][3]:.1f} deg (medians over joints 1-21)",
                flush=True,
            )
    print(
        f"mean over {len(rows)} clips: step error RMS {np.mean([r[1] for r in rows]):.2f} deg, white-noise level "
        f"{np.mean([r[2] for r in rows]):.2f} deg, offset {np.mean([r[3] for r in rows]):.1f} deg"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
