"""Many futures in one picture: the K sampled forecasts of one motion as translucent bodies that
fan out from the observed motion (``shapecast render --samples``, ``shapecast predict --samples K
--render``), as an animation or a strip.

The observed frames are one opaque body (they are the same in every sample). From the first
predicted frame on, each sample is drawn alone over the floor (``render_panel``) and blended in
with weight ``alpha`` where it covers the image, the farthest first; every sample's shadow falls
on the floor. One camera follows all of them, so the spread is seen against the floor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from shapecast.data.motion import Motion, MotionBase
from shapecast.errors import InputError
from shapecast.progress import progress_bar
from shapecast.rendering.labels import draw_text, label_panel
from shapecast.rendering.layers import Layer, hips_of, motion_layers, skeleton_layers
from shapecast.rendering.loop import prepare_animation, prepare_strip
from shapecast.rendering.options import MODEL_COLOURS, OBSERVED_COLOUR, RenderOptions
from shapecast.rendering.output import check_output_path, write_frames, write_png
from shapecast.rendering.raster import coverage
from shapecast.rendering.scene import SHADOW_STRENGTH, render_panel, shadow_mask
from shapecast.rendering.timeline import forecast_frames

__all__ = ["render_samples", "SAMPLES_ALPHA"]

SAMPLES_ALPHA = 0.35
"""Opacity of one sampled future: where a few overlap they read as one likely pose."""


def checked_samples(samples: Sequence[MotionBase]) -> list[MotionBase]:
    """The K sampled futures as a list, refused unless they share representation, length and
    ``predicted_from`` (what drawing them as one fan needs)."""
    samples = list(samples)
    if not samples:
        raise InputError("no sampled futures to draw")
    first = samples[0]
    if any(
        s.representation != first.representation
        or s.num_frames != first.num_frames
        or s.predicted_from != first.predicted_from
        for s in samples
    ):
        raise InputError(
            "sampled futures must be motions of one representation, length and predicted_from", first.source or None
        )
    return samples


def render_samples(
    samples: Sequence[MotionBase],
    out_path: str | Path | None = None,
    options: RenderOptions | None = None,
    alpha: float = SAMPLES_ALPHA,
    title: str | None = None,
    **changes,
) -> Path | np.ndarray:
    """Draw K sampled motions (the same observed frames, each its own future after
    ``predicted_from``: ``Predictor.sample``, ``read_forecast_samples``) into ``out_path``: .gif /
    .mp4 (an animation), .png (a strip at ``options.offsets`` after the last observed frame) or,
    with None, the frames (N, size, size, 3) uint8. ``options`` (with ``changes``) as for
    ``render_motion``; the layout is always one panel."""
    opts = replace(options or RenderOptions(), **changes)
    samples = checked_samples(samples)
    first = samples[0]
    if not 0 < alpha <= 1:
        raise InputError(f"alpha must be in (0, 1], got {alpha}")
    path = None if out_path is None else check_output_path(out_path)
    n_obs = opts.observed_frames if opts.observed_frames is not None else first.predicted_from
    layers = _layers(samples, n_obs, opts)
    for j, layer in enumerate(layers):
        layer.colour = MODEL_COLOURS[j % len(MODEL_COLOURS)]
    name = title or f"{len(samples)} sampled futures"
    strip = path is not None and path.suffix.lower() == ".png"
    if strip:
        clip, headers, cell = prepare_strip(
            layers, "overlay", first.num_frames, first.fps, n_obs, opts, first.source or None
        )
    else:
        frames = opts.frames if opts.frames is not None else forecast_frames(n_obs, first.fps)
        clip, rate = prepare_animation(layers, "overlay", first.num_frames, first.fps, n_obs, path, opts, frames)
    images = []
    with progress_bar("rendering samples", enabled=opts.progress) as bar:
        task = bar.add_task("rendering samples", total=len(clip.frames))
        for k in range(len(clip.frames)):
            image = _composite(clip, k, alpha)
            if opts.labels and not strip:
                image = _label(image, clip, k, name)
            images.append(image)
            bar.advance(task)
    if strip:
        return write_png(_strip(images, headers, name, cell), path)
    frames = np.stack(images)
    return frames if path is None else write_frames(frames, path, rate)


def _layers(samples: list[MotionBase], n_obs: int | None, opts: RenderOptions) -> list[Layer]:
    """One body per sample on the common timeline, the first with the facing the camera follows."""
    rest = {f"sample {j + 1}": s for j, s in enumerate(samples[1:], start=1)}
    if samples[0].representation == Motion.representation:
        return motion_layers(samples[0], rest, replace(opts, observed_frames=n_obs))[0]
    if opts.body not in ("mannequin", "skeleton"):
        raise InputError(
            f"a {samples[0].representation} motion can only be drawn as a skeleton", samples[0].source or None
        )
    first_m, skeleton = samples[0].drawn_joints_m()

    def as_float(j):
        return torch.as_tensor(np.asarray(j), dtype=torch.float32)

    hips = opts.hips if opts.hips is not None else hips_of(skeleton.joint_names)
    return skeleton_layers(
        as_float(first_m),
        {n: as_float(s.drawn_joints_m()[0]) for n, s in rest.items()},
        skeleton.parents,
        n_obs,
        replace(opts, hips=hips),
    )


def _composite(clip, k: int, alpha: float) -> np.ndarray:
    """Output frame k: (H, W, 3) uint8, the observed body opaque or the samples blended in."""
    i = int(clip.frames[k])
    layers, cam, stage = clip.panels[0], clip.cameras[0][k], clip.stage
    bodies = [layer.vertices(np.array([i])) for layer in layers]
    if not layers[0].predicted[i]:  # observed: one body, the same in every sample
        v, n = bodies[0][0][0], bodies[0][1][0]
        image = render_panel(stage, cam, v, n, layers[0].faces, layers[0].albedo(i, v.shape[0]), layers[0].shadow_faces)
    else:
        image = stage.floor_image(cam.eye)
        verts = torch.cat([b[0][0] for b in bodies])
        offsets = np.cumsum([0] + [b[0].shape[1] for b in bodies[:-1]])
        shadow = shadow_mask(
            verts,
            torch.cat([layer.shadow_faces + int(o) for layer, o in zip(layers, offsets)]),
            cam,
            stage.floor_y_m,
            stage.light_world,
        )
        if shadow is not None:
            (y0, y1, x0, x1), s = shadow
            image[y0:y1, x0:x1] *= 1 - SHADOW_STRENGTH * s[..., None]
        eye = torch.as_tensor(cam.eye, dtype=verts.dtype)
        far_first = np.argsort([-float((b[0][0].mean(0) - eye).norm()) for b in bodies])
        for j in far_first:
            layer, v, n = layers[j], bodies[j][0][0], bodies[j][1][0]
            drawn = render_panel(stage, cam, v, n, layer.faces, layer.albedo(i, v.shape[0]), None)
            mask = coverage(cam.project(v), layer.faces, stage.height, stage.width).to(image.dtype)[..., None] * alpha
            image = image + mask * (drawn - image)
    if clip.antialias > 1:
        image = torch.nn.functional.avg_pool2d(image.permute(2, 0, 1)[None], clip.antialias)[0].permute(1, 2, 0)
    return image.clamp(0, 1).mul(255).add(0.5).to(torch.uint8).cpu().numpy()


def _label(image: np.ndarray, clip, k: int, name: str) -> np.ndarray:
    i = int(clip.frames[k])
    layer = clip.panels[0][0]
    if layer.predicted[i]:
        status, colour = f"predicted +{(i - (clip.n_obs or 0) + 1) / clip.fps * 1000:.0f} ms", layer.colour * 0.85
    else:
        status, colour = "observed", OBSERVED_COLOUR * 0.8
    return label_panel(image, name, layer.colour, status, colour, f"frame {i}", f"{i / clip.fps * 1000:.0f} ms")


def _strip(cells: list[np.ndarray], headers: list[tuple[str, str]], name: str, cell: tuple[int, int]) -> np.ndarray:
    """One row of cells (h, w, 3) under their headers (title, subtitle), the name at the left."""
    from PIL import Image, ImageDraw

    h, w = cell
    s = max(10, round(h / 18))
    header = 2 * s + 6
    canvas = Image.new("RGB", (w * len(cells), header + h), (255, 255, 255))
    d = ImageDraw.Draw(canvas)
    for c, ((title, subtitle), img) in enumerate(zip(headers, cells)):
        draw_text(d, (c * w + w // 2, 3), title, s, bold=True, anchor="ma")
        draw_text(d, (c * w + w // 2, 3 + s + 2), subtitle, round(s * 0.8), anchor="ma", fill=(90, 90, 90))
        canvas.paste(Image.fromarray(img), (c * w, header))
    draw_text(d, (s // 2, header + s // 2), name, s, bold=True)
    return np.asarray(canvas)
