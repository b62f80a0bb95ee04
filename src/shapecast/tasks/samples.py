"""Sample renders of an evaluation: for the first windows of each action, the ground truth beside
every model's prediction, through ``shapecast.rendering`` (SMPL stores: a frame strip as the
thesis's Figures 41-44 per window and a GIF of the first window; skeleton stores: a GIF of the joints);
with ``html``, the same windows in 3D in one self-contained page (``shapecast.rendering.web``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.evaluation.evaluate import EvalData, _predict
from shapecast.evaluation.protocols import Protocol, Window
from shapecast.forecast.predictor import Predictor
from shapecast.rendering import RenderOptions, render_motion
from shapecast.rendering.timeline import forecast_frames
from shapecast.rendering.web import ViewerPage

__all__ = ["render_samples"]


def _window_predictions(
    predictors: list[Predictor], data: EvalData, protocol: Protocol, window: Window, action: str, device
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """-> gt (O + P, D) and {model: (O + P, D)} observed frames followed by the prediction."""
    obs, fut = protocol.observed_frames, protocol.predicted_frames
    x = data.features[window.sequence]
    gt = x[window.start : window.start + obs + fut]
    preds = {}
    for p in predictors:
        context = max(p.past_frames, obs)
        past = torch.as_tensor(x[window.start + obs - context : window.start + obs][None], device=device)
        future = _predict(p, past, fut, action)[0].cpu().numpy()
        preds[p.name] = np.concatenate([gt[:obs], future], axis=0)
    return gt, preds


def render_samples(
    predictors: list[Predictor],
    data: EvalData,
    protocol: Protocol,
    windows: dict[str, list[Window]],
    out_dir,
    per_action: int = 1,
    device="cpu",
    html: bool = False,
) -> dict[str, Path]:
    """Render ``per_action`` windows of each action into ``out_dir/samples/``. Returns {label: path};
    with ``html`` also {"html": samples/samples.html}, every window in the browser viewer."""
    out = Path(out_dir) / "samples"
    rep = data.representation
    obs = protocol.observed_frames
    paths: dict[str, Path] = {}
    page = ViewerPage(f"shapecast evaluate: {protocol.name}, sample windows") if html else None
    for action, wins in windows.items():
        for k, w in enumerate(wins[:per_action]):
            gt, preds = _window_predictions(predictors, data, protocol, w, action, device)
            label = f"{action}_{k}"
            smpl = rep.name == Motion.representation
            betas = data.betas.get(w.sequence, np.zeros(10, np.float32))

            def motion(f: np.ndarray, smpl=smpl, betas=betas, action=action) -> Motion | SkeletonMotion:
                if smpl:
                    return Motion(
                        poses=f.reshape(len(f), 24, 3), betas=betas, fps=data.fps, action=action, predicted_from=obs
                    )
                return SkeletonMotion(f, rep.name, data.fps, action=action, predicted_from=obs)

            gt_motion, pred_motions = motion(gt), {m: motion(f) for m, f in preds.items()}
            options = RenderOptions(observed_frames=obs, progress=False)
            if page is not None:
                page.add(
                    gt_motion, pred_motions, options, title=f"{action} {k} (sequence {w.sequence}, frame {w.start})"
                )
            if smpl:
                paths[f"strip_{label}"] = render_motion(
                    gt_motion, pred_motions, out / f"{label}_strip.png", options, size=160
                )
                if k == 0:
                    paths[f"gif_{label}"] = render_motion(
                        gt_motion,
                        pred_motions,
                        out / f"{label}.gif",
                        options,
                        size=256,
                        frames=forecast_frames(obs, data.fps),
                    )
            else:
                # Joint positions are drawn on their source skeleton, the dropped joints filled in.
                paths[f"gif_{label}"] = render_motion(gt_motion, pred_motions, out / f"{label}.gif", options, size=320)
    if page is not None and page.scenes:
        paths["html"] = page.write(out / "samples.html")
    return paths
