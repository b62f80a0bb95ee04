"""The entry points: ground truth beside (or overlaid with) predictions, as frames, GIF / MP4, or
thesis-style PNG strips. ``render_motion`` takes any drawable motion and is what the commands use;
``render_frames``, ``render_comparison``, ``render_strip`` (SMPL) and ``render_skeletons`` (joint
positions) are its fixed-output forms.

Every panel of a clip shares one camera orientation that follows the ground truth, so a
drifting prediction is seen drifting against the floor (``shapecast.rendering.loop``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from shapecast.data.motion import Motion, MotionBase
from shapecast.errors import InputError
from shapecast.rendering.layers import Layer, hips_of, motion_layers, skeleton_layers
from shapecast.rendering.loop import Clip, iter_clip, prepare_animation, prepare_strip, render_clip, strip_image
from shapecast.rendering.options import GROUND_TRUTH, THESIS_STRIP_OFFSETS, RenderOptions
from shapecast.rendering.output import check_output_path, write_frames, write_png
from shapecast.threads import torch_threads

__all__ = [
    "render_motion",
    "iter_motion_frames",
    "clip_layers",
    "render_frames",
    "render_comparison",
    "render_strip",
    "render_skeletons",
    "hips_of",
    "RenderOptions",
    "THESIS_STRIP_OFFSETS",
]


def render_motion(
    ground_truth: MotionBase,
    predictions: Mapping[str, MotionBase] | None = None,
    out_path: str | Path | None = None,
    options: RenderOptions | None = None,
    **changes,
) -> Path | np.ndarray:
    """Draw ``ground_truth`` beside (or overlaid with) ``predictions`` into ``out_path``: .gif or
    .mp4 (an animation), .png (a strip like the thesis's Figures 41-44) or, with None, the
    frames (N, size, P * size, 3) uint8. ``options`` (a ``RenderOptions``; ``changes`` replace
    its fields) say how.

    An SMPL ground truth is drawn as ``options.body``; a motion of another skeleton (H3.6M-32,
    CMU-38) as that skeleton (``SkeletonMotion.drawn_joints_m``, facing found from its hips by
    name), its predictions motions of the same representation. Its
    ``predicted_from`` (or ``options.observed_frames``) marks where the observed input ends. A
    prediction is either on the ground truth's timeline with ``predicted_from`` set (as
    ``Predictor.predict`` returns) or forecast-only frames that start after the observed input.
    """
    opts = replace(options or RenderOptions(), **changes)
    path = _checked_output(out_path, opts)
    with torch_threads(1):  # small tensors: a second intra-op thread only spins
        layers, n_obs = clip_layers(ground_truth, predictions, opts)
        return _render(
            layers, n_obs, ground_truth.num_frames, ground_truth.fps, path, opts, ground_truth.source or None
        )


def clip_layers(
    ground_truth: MotionBase, predictions: Mapping[str, MotionBase] | None, opts: RenderOptions
) -> tuple[list[Layer], int | None]:
    """The bodies ``render_motion`` draws (ground truth first) and the number of observed frames;
    the browser viewer (``shapecast.rendering.web``) shows the same."""
    predictions = dict(predictions or {})
    rep = ground_truth.representation
    if rep is None:
        raise InputError(
            f"{type(ground_truth).__name__} of a mocap rig: retarget it first (shapecast convert)",
            ground_truth.source or None,
        )
    if rep == Motion.representation:
        return motion_layers(ground_truth, predictions, opts)
    if any(p.representation != rep for p in predictions.values()):
        raise InputError(f"predictions of a {rep} motion must be {rep} motions too", ground_truth.source or None)
    if opts.body not in ("mannequin", "skeleton"):
        raise InputError(f"a {rep} motion can only be drawn as a skeleton", ground_truth.source or None)
    n_obs = opts.observed_frames if opts.observed_frames is not None else ground_truth.predicted_from
    joints_m, skeleton = ground_truth.drawn_joints_m()
    gt_m, preds_m = _positions(joints_m, {n: p.drawn_joints_m()[0] for n, p in predictions.items()}, skeleton.parents)
    hips = opts.hips if opts.hips is not None else hips_of(skeleton.joint_names)
    return skeleton_layers(gt_m, preds_m, skeleton.parents, n_obs, replace(opts, hips=hips)), n_obs


def _checked_output(out_path: str | Path | None, opts: RenderOptions) -> Path | None:
    """The output path, its suffix and (for animations) the panel size checked before any work."""
    path = None if out_path is None else check_output_path(out_path)
    if (path is None or path.suffix.lower() != ".png") and opts.size is not None and (opts.size < 32 or opts.size % 2):
        raise InputError(f"size must be an even number >= 32, got {opts.size}")
    return path


def _render(
    layers: list[Layer], n_obs: int | None, num_frames: int, fps: float, path: Path | None, opts: RenderOptions, source
) -> Path | np.ndarray:
    """Draw the layers (on a timeline of ``num_frames`` at ``fps``) into ``path``: a strip for .png,
    an animation for .gif / .mp4, the frames for None."""
    if path is not None and path.suffix.lower() == ".png":
        clip, headers, cell = prepare_strip(layers, "side", num_frames, fps, n_obs, opts, source)
        return write_png(strip_image(clip, headers, opts.progress, cell), path)
    clip, rate = _animation(layers, n_obs, num_frames, fps, path, opts)
    images = render_clip(clip, opts.labels, opts.progress)
    return images if path is None else write_frames(images, path, rate)


def _animation(
    layers: list[Layer], n_obs: int | None, num_frames: int, fps: float, path: Path | None, opts: RenderOptions
) -> tuple[Clip, float]:
    """The clip of an animation (GIF, MP4 or frames) and its frame rate."""
    return prepare_animation(layers, opts.layout, num_frames, fps, n_obs, path, opts, opts.frames)


def iter_motion_frames(
    ground_truth: MotionBase,
    predictions: Mapping[str, MotionBase] | None = None,
    options: RenderOptions | None = None,
    **changes,
) -> Iterator[np.ndarray]:
    """``render_motion(ground_truth, predictions, None, options)``'s frames one at a time, each
    (size, P * size, 3) uint8, drawn a few frames ahead by the render threads: for a writer that
    streams them while they are drawn (memory stays bounded)."""
    opts = replace(options or RenderOptions(), **changes)
    _checked_output(None, opts)
    with torch_threads(1):
        layers, n_obs = clip_layers(ground_truth, predictions, opts)
        clip = _animation(layers, n_obs, ground_truth.num_frames, ground_truth.fps, None, opts)[0]
    return iter_clip(clip, opts.labels, opts.progress)


def _positions(
    ground_truth_m, predictions_m: Mapping, parents: Sequence[int]
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Checked float32 joint positions: ground truth (T, J, 3), predictions (T', J, 3)."""
    gt = torch.as_tensor(np.asarray(ground_truth_m), dtype=torch.float32)
    if gt.ndim != 3 or gt.shape[-1] != 3 or gt.shape[1] != len(parents):
        raise InputError(f"ground truth positions must be (T, {len(parents)}, 3), got {tuple(gt.shape)}")
    if not torch.isfinite(gt).all():
        raise InputError("ground truth positions contain NaN or Inf")
    preds = {}
    for name, p in predictions_m.items():
        p = torch.as_tensor(np.asarray(p), dtype=torch.float32)
        if p.ndim != 3 or p.shape[1:] != gt.shape[1:] or not torch.isfinite(p).all():
            raise InputError(
                f"prediction {name!r} must be finite (T, {gt.shape[1]}, 3) positions, got {tuple(p.shape)}"
            )
        preds[name] = p
    return gt, preds


def render_frames(ground_truth: Motion, predictions: Mapping[str, Motion] | None = None, **options) -> np.ndarray:
    """Render ground truth and predictions to an array (N, size, P * size, 3) uint8, P = 1 +
    len(predictions) panels side by side (one with layout "overlay"). ``options``: fields of
    ``RenderOptions`` (size 512, antialias 1; no progress bar unless ``progress=True``)."""
    return render_motion(_smpl(ground_truth), predictions, None, RenderOptions(progress=False), **options)


def render_comparison(
    ground_truth: Motion, predictions: Mapping[str, Motion] | None, out_path: str | Path, **options
) -> Path:
    """Write ground truth beside each prediction (or overlaid) to ``out_path``: .gif or .mp4
    (a .png path writes the thesis frame strip, see ``render_strip``). ``options``: fields of
    ``RenderOptions`` (size and antialias default to 512 and 1, for a strip 256 and 2); GIFs
    play at most at 50 fps (frames are skipped above that)."""
    return render_motion(_smpl(ground_truth), predictions, out_path, None, **options)


def render_strip(
    ground_truth: Motion, predictions: Mapping[str, Motion] | None, out_path: str | Path, **options
) -> Path:
    """A PNG like the thesis's Figures 41-44: one row per motion (ground truth first), one column
    per frame ``offsets`` after the last observed one (offset 1 = the first predicted frame).
    Offsets beyond the ground truth's end are left out. A motion with no observed/predicted split
    (no ``predicted_from``, ``observed_frames`` or predictions) gets ``len(offsets)`` frames spread
    evenly from its first to its last. Cells are ``size`` high (256), 3/4 as wide, drawn
    ``antialias`` (2) times larger and averaged down. ``options``: fields of ``RenderOptions``."""
    return render_motion(_smpl(ground_truth), predictions, check_output_path(out_path, (".png",)), None, **options)


def render_skeletons(
    ground_truth_m: np.ndarray | torch.Tensor,
    predictions_m: Mapping[str, np.ndarray | torch.Tensor] | None,
    parents: Sequence[int],
    out_path: str | Path | None,
    *,
    fps: float,
    predicted_from: int | None = None,
    hips: tuple[int, int] | None = None,
    size: int | None = None,
    layout: str = "side",
    out_fps: float | None = None,
    frames: slice | Sequence[int] | None = None,
    labels: bool = True,
    antialias: int | None = None,
    ground_truth_label: str = GROUND_TRUTH,
    progress: bool = True,
) -> Path | np.ndarray:
    """Skeleton-only motions (H3.6M-32, CMU-38, any rig): joint positions in metres, Y up.

    ground_truth_m: (T, J, 3); predictions_m: name -> (T, J, 3) on the same timeline (frames
    from ``predicted_from`` on are predicted) or (T', J, 3) forecast-only frames starting at
    ``predicted_from``. hips: (left, right) joint indices to find the facing direction (default:
    the root's first two children; ``hips_of(joint_names)`` finds them by name). Writes
    .gif/.mp4/.png (strip) or, with ``out_path=None``, returns the frames (N, size, P * size, 3)
    uint8; size and antialias default to 512 and 1, for a strip 256 and 2.
    """
    opts = RenderOptions(
        size=size,
        fps=out_fps,
        frames=frames,
        layout=layout,
        antialias=antialias,
        ground_truth_label=ground_truth_label,
        labels=labels,
        progress=progress,
        hips=hips,
    )
    path = _checked_output(out_path, opts)
    gt, preds = _positions(ground_truth_m, predictions_m or {}, parents)
    layers = skeleton_layers(gt, preds, parents, predicted_from, opts)
    return _render(layers, predicted_from, gt.shape[0], fps, path, opts, None)


def _smpl(motion: Motion) -> Motion:
    if getattr(motion, "representation", None) != Motion.representation:
        raise InputError(f"ground truth must be a Motion, got {type(motion).__name__}")
    return motion
