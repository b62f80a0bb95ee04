"""Drawing a clip: layers grouped in panels under one camera per panel and frame, drawn by a few
threads (torch releases the GIL inside its kernels), labelled, as frames or as a strip image."""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from shapecast.errors import InputError
from shapecast.progress import progress_bar
from shapecast.rendering.camera import Camera, follow_cameras
from shapecast.rendering.labels import draw_text, label_panel, to_rgb8
from shapecast.rendering.layers import Layer
from shapecast.rendering.options import GROUND_TRUTH, OBSERVED_COLOUR, RenderOptions
from shapecast.rendering.output import GIF_MAX_FPS
from shapecast.rendering.scene import Stage, render_panel
from shapecast.rendering.timeline import output_frames, strip_frames
from shapecast.threads import torch_threads

__all__ = [
    "Clip",
    "prepare",
    "prepare_strip",
    "prepare_animation",
    "iter_clip",
    "render_clip",
    "strip_image",
    "render_threads",
]


@dataclass
class Clip:
    """Layers grouped in panels plus the shared camera and stage for a set of output frames."""

    panels: list[list[Layer]]
    frames: np.ndarray  # (N,) indices into the layers' timeline
    cameras: list[list[Camera]]  # per panel, per output frame
    stage: Stage
    fps: float
    n_obs: int | None
    antialias: int = 1  # panels are drawn this many times larger and averaged down


def prepare(
    layers: list[Layer],
    layout: str,
    frames: np.ndarray,
    fps: float,
    n_obs: int | None,
    size: tuple[int, int],
    smooth_s: float = 0.5,
    antialias: int = 1,
    azimuth_deg: float = 30.0,
) -> Clip:
    """The clip of ``frames`` (N,) of ``layers`` in panels of ``size`` (H, W) pixels: ``layout``
    "side" puts each layer in its own panel, "overlay" all in one."""
    if layout not in ("side", "overlay"):
        raise InputError(f"layout must be 'side' or 'overlay', got {layout!r}")
    if antialias not in (1, 2, 3, 4):
        raise InputError(f"antialias must be 1 (off), 2, 3 or 4, got {antialias!r}")
    size = (size[0] * antialias, size[1] * antialias)
    gt = layers[0]
    floor_y = math.inf
    samples = []  # per layer (N, ~3000, 3): the points the cameras keep in view
    for j, layer in enumerate(layers):
        parts = []
        for i in range(0, len(frames), 64):
            v = layer.vertices(frames[i : i + 64])[0]
            if j == 0:
                floor_y = min(floor_y, float(v[..., 1].amin()))
            parts.append(v[:, :: max(1, v.shape[1] // 3000)].cpu().numpy())
        samples.append(np.concatenate(parts))
    panels = [[layer] for layer in layers] if layout == "side" else [layers]
    groups = [samples[j : j + 1] for j in range(len(layers))] if layout == "side" else [samples]
    cams = follow_cameras(
        [g[0].mean(axis=1) for g in groups],
        [np.concatenate(g, axis=1) for g in groups],
        gt.facing,
        floor_y,
        size,
        fps,
        azimuth_deg=azimuth_deg,
        smooth_s=smooth_s,
    )
    target_dist = float(np.linalg.norm((cams[0][0].eye - groups[0][0][0].mean(axis=0))[[0, 2]]))
    stage = Stage.build(cams[0][0], floor_y, target_dist)
    return Clip(panels, frames, cams, stage, fps, n_obs, antialias)


def prepare_strip(
    layers: list[Layer], layout: str, num_frames: int, fps: float, n_obs: int | None, opts: RenderOptions, source
) -> tuple[Clip, list, tuple[int, int]]:
    """A strip's (.png) clip of ``layers`` on a timeline of ``num_frames`` at ``fps``: the frames at
    ``opts.offsets``, their headers and the cell size (H, W)."""
    idx, headers = strip_frames(num_frames, fps, n_obs, opts.offsets, source)
    size = opts.size or 256
    cell = (size, (size * 3 // 4) // 2 * 2)
    # Strip cells follow their bodies exactly: no smoothing over time.
    clip = prepare(
        layers,
        layout,
        idx,
        fps,
        n_obs,
        cell,
        smooth_s=0.0,
        antialias=opts.antialias or 2,
        azimuth_deg=opts.azimuth_deg,
    )
    return clip, headers, cell


def prepare_animation(
    layers: list[Layer],
    layout: str,
    num_frames: int,
    fps: float,
    n_obs: int | None,
    path: Path | None,
    opts: RenderOptions,
    frames: int | None,
) -> tuple[Clip, float]:
    """The clip of an animation (GIF, MP4 or frames; ``path``'s suffix, None: frames) of ``frames``
    output frames (None: all) of ``layers`` on a timeline of ``num_frames`` at ``fps``, and its
    frame rate."""
    size = opts.size or 512
    max_fps = GIF_MAX_FPS if path is not None and path.suffix.lower() == ".gif" else None
    idx, rate = output_frames(num_frames, fps, opts.fps, frames, max_fps)
    return prepare(
        layers, layout, idx, fps, n_obs, (size, size), antialias=opts.antialias or 1, azimuth_deg=opts.azimuth_deg
    ), rate


def _draw(clip: Clip, k: int, p: int) -> np.ndarray:
    """Panel p at output frame k -> (H, W, 3) uint8 without labels."""
    i = int(clip.frames[k])
    panel, cam = clip.panels[p], clip.cameras[p][k]
    verts, normals, faces, shadow, albedo = [], [], [], [], []
    offset = 0
    # In an overlay the predictions' observed frames are the ground truth's: draw them once.
    shown = [layer for j, layer in enumerate(panel) if j == 0 or len(panel) == 1 or layer.predicted[i]]
    for layer in shown:
        v, n = layer.vertices(np.array([i]))
        v, n = v[0], n[0]
        verts.append(v)
        normals.append(n)
        faces.append(layer.faces + offset)
        shadow.append(layer.shadow_faces + offset)
        albedo.append(layer.albedo(i, v.shape[0]))
        offset += v.shape[0]
    image = render_panel(
        clip.stage, cam, torch.cat(verts), torch.cat(normals), torch.cat(faces), torch.cat(albedo), torch.cat(shadow)
    )
    if clip.antialias > 1:
        image = (
            torch.nn.functional.avg_pool2d(image.permute(2, 0, 1)[None], clip.antialias)[0]
            .permute(1, 2, 0)
            .contiguous()
        )
    return image.mul_(255).add_(0.5).to(torch.uint8).cpu().numpy()  # every term is within [0, 1]


def _status(clip: Clip, layer: Layer, i: int, is_gt: bool) -> tuple[str, np.ndarray]:
    if not layer.predicted[i]:
        return "observed", OBSERVED_COLOUR * 0.8
    after_ms = (i - (clip.n_obs or 0) + 1) / clip.fps * 1000
    truth = is_gt and layer.name == GROUND_TRUTH
    return (f"ground truth +{after_ms:.0f} ms" if truth else f"predicted +{after_ms:.0f} ms"), layer.colour * 0.85


def _labelled(clip: Clip, k: int, panel: list[Layer], image: np.ndarray, is_gt: bool) -> np.ndarray:
    i = int(clip.frames[k])
    frame_text = f"frame {i}"
    time_text = f"{i / clip.fps * 1000:.0f} ms"
    if len(panel) == 1:
        layer = panel[0]
        status, status_colour = _status(clip, layer, i, is_gt)
        return label_panel(image, layer.name, layer.colour, status, status_colour, frame_text, time_text)
    # Overlay: a legend of every layer, the status of the first prediction.
    status, status_colour = _status(clip, panel[-1], i, False)
    image = label_panel(image, panel[0].name, panel[0].colour, status, status_colour, frame_text, time_text)
    from PIL import Image, ImageDraw

    im = Image.fromarray(image)
    d = ImageDraw.Draw(im)
    s = max(10, round(image.shape[0] / 26))
    for j, layer in enumerate(panel[1:], start=1):
        y = s // 2 + 2 + j * (s + s // 2)
        d.rounded_rectangle((s // 2 + 2, y + 2, s // 2 + 2 + s, y + s + 2), radius=s // 4, fill=to_rgb8(layer.colour))
        draw_text(d, (s * 2 + 2, y), layer.name, s, bold=True)
    return np.asarray(im)


def iter_clip(clip: Clip, labels: bool, progress: bool) -> Iterator[np.ndarray]:
    """The output frames in order, panels side by side: (H, P * W, 3) uint8 each, drawn by
    ``render_threads()`` threads a few frames ahead of the consumer (memory stays bounded)."""

    def frame(k: int) -> np.ndarray:
        tiles = []
        for p, panel in enumerate(clip.panels):
            img = _draw(clip, k, p)
            tiles.append(_labelled(clip, k, panel, img, p == 0) if labels else img)
        return tiles[0] if len(tiles) == 1 else np.concatenate(tiles, axis=1)

    workers = render_threads()
    # Parallel over frames, not inside each small kernel.
    with (
        torch_threads(1) if workers > 1 else nullcontext(),
        progress_bar("rendering", enabled=progress) as bar,
        ThreadPoolExecutor(workers) as pool,
    ):
        task = bar.add_task("rendering", total=len(clip.frames))
        ahead: deque = deque()
        for k in range(len(clip.frames)):
            ahead.append(pool.submit(frame, k))
            if len(ahead) > 2 * workers:
                yield ahead.popleft().result()
                bar.advance(task)
        while ahead:
            yield ahead.popleft().result()
            bar.advance(task)


def render_clip(clip: Clip, labels: bool, progress: bool) -> np.ndarray:
    """All output frames, panels side by side: (N, H, P * W, 3) uint8."""
    h, w = clip.stage.height // clip.antialias, clip.stage.width // clip.antialias
    out = np.empty((len(clip.frames), h, w * len(clip.panels), 3), np.uint8)
    for k, image in enumerate(iter_clip(clip, labels, progress)):
        out[k] = image
    return out


def render_threads() -> int:
    """Render threads: $SHAPECAST_RENDER_THREADS, else the CPU count (at most 8)."""
    env = os.environ.get("SHAPECAST_RENDER_THREADS")
    return max(1, int(env)) if env else max(1, min(8, os.cpu_count() or 1))


def strip_image(clip: Clip, headers: Sequence[tuple[str, str]], progress: bool, cell: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8: rows are the panels (ground truth first), columns the clip's frames, each
    under its header (title, subtitle); cells are ``cell`` (h, w)."""
    from PIL import Image, ImageDraw

    h, w = cell
    s = max(10, round(h / 18))
    header = 2 * s + 6
    rows = len(clip.panels)
    canvas = Image.new("RGB", (w * len(clip.frames), header + h * rows), (255, 255, 255))
    d = ImageDraw.Draw(canvas)
    with progress_bar("strip", enabled=progress) as bar:
        task = bar.add_task("strip", total=rows * len(clip.frames))
        for c, (title, subtitle) in enumerate(headers):
            draw_text(d, (c * w + w // 2, 3), title, s, bold=True, anchor="ma")
            draw_text(d, (c * w + w // 2, 3 + s + 2), subtitle, round(s * 0.8), anchor="ma", fill=(90, 90, 90))
            for r, _panel in enumerate(clip.panels):
                img = _draw(clip, c, r)
                canvas.paste(Image.fromarray(img), (c * w, header + r * h))
                bar.advance(task)
        for r, panel in enumerate(clip.panels):
            layer = panel[0]
            y = header + r * h + s // 2
            d.rounded_rectangle((s // 2, y + 2, s // 2 + s, y + s + 2), radius=s // 4, fill=to_rgb8(layer.colour))
            draw_text(d, (2 * s, y), layer.name, s, bold=True)
        for c in range(1, len(clip.frames)):
            d.line((c * w, header, c * w, header + h * rows), fill=(255, 255, 255), width=2)
        for r in range(1, rows):
            d.line((0, header + r * h, w * len(clip.frames), header + r * h), fill=(255, 255, 255), width=2)
    return np.asarray(canvas)
