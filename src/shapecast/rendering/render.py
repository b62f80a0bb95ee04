"""Ground truth beside (or overlaid with) predictions, as frames, GIF/MP4, or thesis-style strips.

A *layer* is one body over the output timeline: its vertices per frame, its faces and which
frames are predicted. Panels hold layers; every panel of a clip shares one camera that follows the
ground truth, so a drifting prediction is seen drifting against the floor.

Colours: observed frames are grey-blue in every panel; the ground truth's future is blue; each
model's predicted frames have the model's own colour.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.rendering.camera import Camera, facing_direction, follow_cameras
from shapecast.rendering.labels import draw_text, label_panel, to_rgb8
from shapecast.rendering.output import GIF_MAX_FPS, check_output_path, write_frames, write_png
from shapecast.rendering.scene import Stage, render_panel

__all__ = ["render_frames", "render_comparison", "render_strip", "render_skeletons", "hips_of", "THESIS_STRIP_OFFSETS"]

OBSERVED_COLOUR = np.array([0.70, 0.72, 0.76])
GROUND_TRUTH_COLOUR = np.array([0.27, 0.46, 0.74])
MODEL_COLOURS = (
    np.array([0.93, 0.49, 0.16]),  # orange
    np.array([0.22, 0.64, 0.36]),  # green
    np.array([0.82, 0.26, 0.45]),  # raspberry
    np.array([0.55, 0.38, 0.78]),  # purple
    np.array([0.83, 0.68, 0.12]),  # mustard
    np.array([0.13, 0.62, 0.70]),  # teal
    np.array([0.60, 0.40, 0.25]),  # brown
    np.array([0.93, 0.52, 0.72]),  # pink
    np.array([0.50, 0.56, 0.16]),  # olive
    np.array([0.36, 0.20, 0.52]),  # dark violet
)
THESIS_STRIP_OFFSETS = (2, 4, 8, 10, 20, 30, 40, 50)
BODIES = ("mannequin", "smpl", "skeleton")
_KEEP_VERTICES_BYTES = 256 * 2**20  # per body: keep every frame's vertices below this, else recompute


@dataclass
class _Layer:
    """One body over the output timeline (T frames)."""

    name: str
    colour: np.ndarray  # (3,) colour of predicted frames (ground truth: its future)
    predicted: np.ndarray  # (T,) bool
    faces: torch.Tensor  # (F, 3)
    shadow_faces: torch.Tensor  # (F', 3) coarse faces for the shadow
    vertices: Callable[[np.ndarray], tuple[torch.Tensor, torch.Tensor]]  # frames (n,) -> (n, V, 3) twice: points, unit normals
    facing: np.ndarray | None = None  # (3,) mean facing direction (ground truth only)

    def albedo(self, i: int, num_vertices: int) -> torch.Tensor:
        c = self.colour if self.predicted[i] else OBSERVED_COLOUR
        return torch.as_tensor(c, dtype=torch.float32).expand(num_vertices, 3)


# ------------------------------------------------------------------------------------------
# Timelines: predictions aligned to the ground truth
# ------------------------------------------------------------------------------------------


def _observed_count(gt: Motion, predictions: Mapping[str, Motion], observed_frames: int | None) -> int | None:
    if observed_frames is not None:
        return int(observed_frames)
    if gt.predicted_from is not None:
        return gt.predicted_from
    starts = {p.predicted_from for p in predictions.values() if p.predicted_from}
    return min(starts) if starts else None


def _aligned(gt: Motion, pred: Motion, name: str, n_obs: int | None) -> tuple[Motion, np.ndarray]:
    """``pred`` on the ground truth's timeline (gt.num_frames frames) and its predicted mask.

    A prediction with ``predicted_from > 0`` starts with its observed frames, at the ground truth's
    frame 0 (what ``Predictor.predict`` returns); one without is forecast only and starts right
    after the ground truth's observed frames. Frames it lacks are the ground truth's (before) or
    its last frame held (after).
    """
    if abs(pred.fps - gt.fps) > 1e-3 * gt.fps:
        raise InputError(f"prediction {name!r} is at {pred.fps:g} fps, the ground truth at {gt.fps:g} fps", pred.source or None)
    if pred.predicted_from:
        start = 0
    elif n_obs is None:
        raise InputError(f"prediction {name!r} holds only forecast frames: say where they start (ground truth's predicted_from or observed_frames)", pred.source or None)
    else:
        start = n_obs
    src = np.arange(gt.num_frames) - start
    own = src >= 0
    src = np.clip(src, 0, pred.num_frames - 1)
    poses = np.where(own[:, None, None], pred.poses[src], gt.poses)
    trans = np.where(own[:, None], pred.trans[src], gt.trans)
    predicted = own & pred.is_predicted[src] if start == 0 else own
    return Motion(poses, pred.betas, trans, gt.fps, pred.gender, source=pred.source), predicted


# ------------------------------------------------------------------------------------------
# Bodies -> layers
# ------------------------------------------------------------------------------------------


def _vertex_source(compute: Callable, num_frames: int, num_vertices: int) -> Callable:
    """Keep all frames' vertices and normals when they fit in memory, else compute them per request."""
    if num_frames * num_vertices * 24 > _KEEP_VERTICES_BYTES:
        return compute
    verts, normals = compute(np.arange(num_frames))
    return lambda idx: (verts[torch.as_tensor(idx)], normals[torch.as_tensor(idx)])


def _body_layer(
    motion: Motion, predicted: np.ndarray, name: str, colour, body: str, smpl_model, device
) -> _Layer:
    from shapecast.body.mesh import MannequinBody, SmplBody, cluster_faces

    if body not in BODIES:
        raise InputError(f"body must be one of {BODIES}, got {body!r}")
    rest_pose = (np.zeros((1, 24, 3), np.float32), np.zeros((1, 3), np.float32))
    if body == "smpl" or (body == "skeleton" and smpl_model is not None):
        model = SmplBody(smpl_model, motion.betas, motion.gender, device=device)
    else:
        model = MannequinBody(motion.betas, device=device)
    if body == "skeleton":
        from shapecast.body.smpl import SMPL_PARENTS

        joints = torch.as_tensor(model.joints(motion.poses, motion.trans), device=device)
        return _positions_layer(joints, SMPL_PARENTS, predicted, name, colour)
    rest = model.vertices(*rest_pose)[0].cpu().numpy()
    shadow = torch.as_tensor(cluster_faces(rest, model.faces.cpu().numpy(), 0.04), device=device)

    def compute(idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        return model.vertices_and_normals(motion.poses[idx], motion.trans[idx])

    return _Layer(name, np.asarray(colour), predicted, model.faces, shadow, _vertex_source(compute, motion.num_frames, rest.shape[0]))


def _positions_layer(joints_m: torch.Tensor, parents, predicted: np.ndarray, name: str, colour) -> _Layer:
    from shapecast.body.mesh import skeleton_mesh, vertex_normals

    verts, faces = skeleton_mesh(joints_m, parents)
    verts = verts.to(joints_m.device)
    faces = faces.to(joints_m.device)
    normals = vertex_normals(verts, faces)
    return _Layer(name, np.asarray(colour), predicted, faces, faces, lambda idx: (verts[torch.as_tensor(idx)], normals[torch.as_tensor(idx)]))


def _root_facing(motion: Motion) -> np.ndarray:
    from shapecast.geometry.rotations import rotvec_to_rotmat

    return facing_direction(rotvec_to_rotmat(torch.as_tensor(motion.poses[:, 0], dtype=torch.float64)).numpy())


def hips_of(joint_names: Sequence[str]) -> tuple[int, int] | None:
    """(left, right) hip joint indices from joint names (SMPL, H3.6M, CMU, BVH styles), or None."""
    names = [n.lower() for n in joint_names]
    for part in ("upleg", "femur", "thigh", "hip"):
        left = [i for i, n in enumerate(names) if part in n and (n.startswith("l") or "left" in n) and "hipjoint" not in n]
        right = [i for i, n in enumerate(names) if part in n and (n.startswith("r") or "right" in n) and "hipjoint" not in n]
        if left and right:
            return left[0], right[0]
    return None


def _hips_facing(joints_m: np.ndarray, left: int, right: int) -> np.ndarray:
    """Mean facing direction from the hips: a body whose left hip is towards ``side`` faces
    ``side x up`` (left on +X: facing +Z, as SMPL)."""
    side = (joints_m[:, left] - joints_m[:, right]).mean(0)
    f = np.cross(side, [0.0, 1.0, 0.0])
    f[1] = 0
    n = np.linalg.norm(f)
    return f / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])


# ------------------------------------------------------------------------------------------
# The renderer
# ------------------------------------------------------------------------------------------


@dataclass
class _Clip:
    """Layers grouped in panels plus the shared camera and stage for a set of output frames."""

    panels: list[list[_Layer]]
    frames: np.ndarray  # (N,) indices into the layers' timeline
    cameras: list[list[Camera]]  # per panel, per output frame
    stage: Stage
    fps: float
    n_obs: int | None
    antialias: int = 1  # panels are drawn this many times larger and averaged down


def _prepare(
    layers: list[_Layer],
    layout: str,
    frames: np.ndarray,
    fps: float,
    n_obs: int | None,
    size: tuple[int, int],
    smooth_s: float = 0.5,
    antialias: int = 1,
    azimuth_deg: float = 30.0,
) -> _Clip:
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
        [g[0].mean(axis=1) for g in groups], [np.concatenate(g, axis=1) for g in groups], gt.facing, floor_y, size, fps, azimuth_deg=azimuth_deg, smooth_s=smooth_s
    )
    target_dist = float(np.linalg.norm((cams[0][0].eye - groups[0][0][0].mean(axis=0))[[0, 2]]))
    stage = Stage.build(cams[0][0], floor_y, target_dist)
    return _Clip(panels, frames, cams, stage, fps, n_obs, antialias)


def _draw(clip: _Clip, k: int, p: int) -> np.ndarray:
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
    image = render_panel(clip.stage, cam, torch.cat(verts), torch.cat(normals), torch.cat(faces), torch.cat(albedo), torch.cat(shadow))
    if clip.antialias > 1:
        image = torch.nn.functional.avg_pool2d(image.permute(2, 0, 1)[None], clip.antialias)[0].permute(1, 2, 0).contiguous()
    return image.mul_(255).add_(0.5).to(torch.uint8).cpu().numpy()  # every term is within [0, 1]


def _status(clip: _Clip, layer: _Layer, i: int, is_gt: bool) -> tuple[str, np.ndarray]:
    if not layer.predicted[i]:
        return "observed", OBSERVED_COLOUR * 0.8
    after_ms = (i - (clip.n_obs or 0) + 1) / clip.fps * 1000
    truth = is_gt and layer.name == "ground truth"
    return (f"ground truth +{after_ms:.0f} ms" if truth else f"predicted +{after_ms:.0f} ms"), layer.colour * 0.85


def _labelled(clip: _Clip, k: int, panel: list[_Layer], image: np.ndarray, is_gt: bool) -> np.ndarray:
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


def _progress(total: int, description: str, enabled: bool):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), disable=not enabled, transient=False
    )


def _render_clip(clip: _Clip, labels: bool, progress: bool) -> np.ndarray:
    """All output frames, panels side by side: (N, H, P * W, 3) uint8. Frames are drawn by a few
    threads (torch releases the GIL inside its kernels)."""

    def frame(k: int) -> np.ndarray:
        tiles = []
        for p, panel in enumerate(clip.panels):
            img = _draw(clip, k, p)
            tiles.append(_labelled(clip, k, panel, img, p == 0) if labels else img)
        return np.concatenate(tiles, axis=1)

    out = []
    workers = _workers()
    threads = torch.get_num_threads()
    if workers > 1:
        torch.set_num_threads(1)  # parallel over frames, not inside each small kernel
    try:
        with _progress(len(clip.frames), "rendering", progress) as bar, ThreadPoolExecutor(workers) as pool:
            task = bar.add_task("rendering", total=len(clip.frames))
            for image in pool.map(frame, range(len(clip.frames))):
                out.append(image)
                bar.advance(task)
    finally:
        torch.set_num_threads(threads)
    return np.stack(out)


def _workers() -> int:
    """Render threads: $SHAPECAST_RENDER_THREADS, else the CPU count (at most 8)."""
    env = os.environ.get("SHAPECAST_RENDER_THREADS")
    return max(1, int(env)) if env else max(1, min(8, os.cpu_count() or 1))


# ------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------


def _motion_layers(
    ground_truth: Motion,
    predictions: Mapping[str, Motion] | None,
    body: str,
    smpl_model,
    observed_frames: int | None,
    device,
    ground_truth_label: str = "ground truth",
) -> tuple[list[_Layer], int | None]:
    if not isinstance(ground_truth, Motion):
        raise InputError(f"ground truth must be a Motion, got {type(ground_truth).__name__}")
    predictions = dict(predictions or {})
    n_obs = _observed_count(ground_truth, predictions, observed_frames)
    if n_obs is not None and not 0 <= n_obs <= ground_truth.num_frames:
        raise InputError(f"observed frames {n_obs} outside 0..{ground_truth.num_frames}", ground_truth.source or None)
    t = ground_truth.num_frames
    gt_future = np.arange(t) >= (t if n_obs is None else n_obs)
    # A "ground truth" that is itself a forecast (e.g. ``predict --render``) gets a model's colour.
    is_truth = ground_truth_label == "ground truth"
    colours = MODEL_COLOURS if is_truth else MODEL_COLOURS[1:] + MODEL_COLOURS[:1]
    gt_layer = _body_layer(
        ground_truth, gt_future, ground_truth_label, GROUND_TRUTH_COLOUR if is_truth else MODEL_COLOURS[0], body, smpl_model, device
    )
    gt_layer.facing = _root_facing(ground_truth)
    layers = [gt_layer]
    for j, (name, pred) in enumerate(predictions.items()):
        if not isinstance(pred, Motion):
            raise InputError(f"prediction {name!r} must be a Motion, got {type(pred).__name__}")
        aligned, predicted = _aligned(ground_truth, pred, name, n_obs)
        layers.append(_body_layer(aligned, predicted, name, colours[j % len(colours)], body, smpl_model, device))
    return layers, n_obs


def _output_frames(num_frames: int, src_fps: float, fps: float | None, frames, max_fps: float | None) -> tuple[np.ndarray, float]:
    """Frame indices to render and the output rate: ``fps`` below the motion's rate skips frames."""
    idx = np.arange(num_frames)
    if frames is not None:
        idx = idx[frames] if isinstance(frames, slice) else np.asarray(list(frames), dtype=int)
        if idx.size == 0 or idx.min() < 0 or idx.max() >= num_frames:
            raise InputError(f"frames must select frames within 0..{num_frames - 1}")
    want = src_fps if fps is None else float(fps)
    if max_fps is not None:
        want = min(want, max_fps)
    step = max(1, math.ceil(src_fps / want - 1e-6)) if want < src_fps else 1
    return idx[::step], src_fps / step


def _square_clip(
    ground_truth, predictions, size, fps, max_fps, body, smpl_model, layout, frames, observed_frames, antialias, ground_truth_label, device, azimuth_deg=30.0
) -> tuple[_Clip, float]:
    """The clip of ``size`` x ``size`` panels that render_frames and render_comparison draw, and its output fps."""
    if size < 32 or size % 2:
        raise InputError(f"size must be an even number >= 32, got {size}")
    layers, n_obs = _motion_layers(ground_truth, predictions, body, smpl_model, observed_frames, device, ground_truth_label)
    idx, out_fps = _output_frames(ground_truth.num_frames, ground_truth.fps, fps, frames, max_fps)
    return _prepare(layers, layout, idx, ground_truth.fps, n_obs, (size, size), antialias=antialias, azimuth_deg=azimuth_deg), out_fps


def render_frames(
    ground_truth: Motion,
    predictions: Mapping[str, Motion] | None = None,
    *,
    size: int = 512,
    fps: float | None = None,
    body: str = "mannequin",
    smpl_model: str | Path | None = None,
    layout: str = "side",
    frames: slice | Sequence[int] | None = None,
    observed_frames: int | None = None,
    labels: bool = True,
    antialias: int = 1,
    ground_truth_label: str = "ground truth",
    progress: bool = False,
    device: str | torch.device = "cpu",
    azimuth_deg: float = 30.0,
) -> np.ndarray:
    """Render ground truth and predictions to an array (N, size, P * size, 3) uint8.

    ground_truth: the reference motion; its ``predicted_from`` (or ``observed_frames``) marks
    where the observed input ends. predictions: name -> Motion, either on the ground truth's
    timeline with ``predicted_from`` set (as ``Predictor.predict`` returns) or forecast-only
    frames that start after the observed input. body: "mannequin" (free, default; shaped by the
    betas read as SMPL-X betas), "smpl" (needs ``smpl_model`` or $SHAPECAST_SMPL_DIR) or
    "skeleton". layout: "side" (one panel per motion, P = 1 + len(predictions)) or "overlay"
    (one panel). fps: output rate (frames are skipped to reach it; None = the motion's).
    antialias: draw each panel 2-4 times larger and average it down (smooth edges, ~a^2 slower).
    ground_truth_label: the first panel's name; anything but "ground truth" marks the reference
    as a forecast itself (its frames after ``predicted_from`` are "predicted", in a model colour).
    azimuth_deg: where the camera stands, in degrees to the left of the ground truth's facing.
    """
    clip, _ = _square_clip(
        ground_truth, predictions, size, fps, None, body, smpl_model, layout, frames, observed_frames, antialias, ground_truth_label, device, azimuth_deg
    )
    return _render_clip(clip, labels, progress)


def render_comparison(
    ground_truth: Motion,
    predictions: Mapping[str, Motion] | None,
    out_path: str | Path,
    *,
    size: int = 512,
    fps: float | None = None,
    body: str = "mannequin",
    smpl_model: str | Path | None = None,
    layout: str = "side",
    frames: slice | Sequence[int] | None = None,
    observed_frames: int | None = None,
    antialias: int = 1,
    ground_truth_label: str = "ground truth",
    progress: bool = True,
    device: str | torch.device = "cpu",
) -> Path:
    """Write ground truth beside each prediction (or overlaid) to ``out_path``: .gif or .mp4
    (a .png path writes the thesis frame strip, see ``render_strip``). Arguments as in
    ``render_frames``; GIFs play at most at 50 fps (frames are skipped above that)."""
    out_path = check_output_path(out_path)
    if out_path.suffix.lower() == ".png":
        return render_strip(
            ground_truth, predictions, out_path, body=body, smpl_model=smpl_model, observed_frames=observed_frames,
            ground_truth_label=ground_truth_label, progress=progress, device=device,
        )  # fmt: skip
    max_fps = GIF_MAX_FPS if out_path.suffix.lower() == ".gif" else None
    clip, out_fps = _square_clip(
        ground_truth, predictions, size, fps, max_fps, body, smpl_model, layout, frames, observed_frames, antialias, ground_truth_label, device
    )
    images = _render_clip(clip, True, progress)
    return write_frames(images, out_path, out_fps)


def _strip(clip: _Clip, headers: Sequence[tuple[str, str]], progress: bool, cell: tuple[int, int]) -> np.ndarray:
    """Rows: panels (ground truth first); columns: the selected frames, each under its header
    (title, subtitle)."""
    from PIL import Image, ImageDraw

    h, w = cell
    s = max(10, round(h / 18))
    header = 2 * s + 6
    rows = len(clip.panels)
    canvas = Image.new("RGB", (w * len(clip.frames), header + h * rows), (255, 255, 255))
    d = ImageDraw.Draw(canvas)
    with _progress(rows * len(clip.frames), "strip", progress) as bar:
        task = bar.add_task("strip", total=rows * len(clip.frames))
        for c, (title, subtitle) in enumerate(headers):
            draw_text(d, (c * w + w // 2, 3), title, s, bold=True, anchor="ma")
            draw_text(d, (c * w + w // 2, 3 + s + 2), subtitle, round(s * 0.8), anchor="ma", fill=(90, 90, 90))
            for r, panel in enumerate(clip.panels):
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


def render_strip(
    ground_truth: Motion,
    predictions: Mapping[str, Motion] | None,
    out_path: str | Path,
    *,
    offsets: Sequence[int] = THESIS_STRIP_OFFSETS,
    observed_frames: int | None = None,
    size: int = 256,
    body: str = "mannequin",
    smpl_model: str | Path | None = None,
    antialias: int = 2,
    ground_truth_label: str = "ground truth",
    progress: bool = True,
    device: str | torch.device = "cpu",
) -> Path:
    """A PNG like the thesis's Figures 41-44: one row per motion (ground truth first), one column
    per frame ``offsets`` after the last observed one (offset 1 = the first predicted frame).
    Offsets beyond the ground truth's end are left out. A motion with no observed/predicted split
    (no ``predicted_from``, ``observed_frames`` or predictions) gets ``len(offsets)`` frames spread
    evenly from its first to its last. Cells are ``size`` high, 3/4 as wide, drawn ``antialias``
    times larger and averaged down."""
    out_path = check_output_path(out_path, (".png",))
    layers, n_obs = _motion_layers(ground_truth, predictions, body, smpl_model, observed_frames, device, ground_truth_label)
    idx, headers = _strip_frames(ground_truth.num_frames, ground_truth.fps, n_obs, offsets, ground_truth.source or None)
    cell = (size, (size * 3 // 4) // 2 * 2)
    clip = _prepare(layers, "side", idx, ground_truth.fps, n_obs, cell, smooth_s=0.0, antialias=antialias)
    return write_png(_strip(clip, headers, progress, cell), out_path)


def _strip_frames(num_frames: int, fps: float, n_obs: int | None, offsets: Sequence[int], source) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """The frames of a strip (N,) and their headers: ``offsets`` after the last observed frame, or,
    with nothing observed (``n_obs`` None), ``len(offsets)`` frames spread evenly over the motion."""
    if n_obs is None:
        idx = np.unique(np.linspace(0, num_frames - 1, min(len(offsets), num_frames)).round().astype(int))
        return idx, [(f"frame {i}", f"{i / fps:.2f} s") for i in idx]
    if n_obs < 1:
        raise InputError("a strip needs observed frames: predicted_from (or observed_frames) of 0 leaves none", source)
    kept = [int(o) for o in offsets if n_obs - 1 + int(o) < num_frames]
    if not kept:
        raise InputError(f"no strip frame falls inside the {num_frames} frames", source)
    return np.array([n_obs - 1 + o for o in kept]), [(f"+{o}", f"{o / fps * 1000:.0f} ms") for o in kept]


def render_skeletons(
    ground_truth_m: np.ndarray | torch.Tensor,
    predictions_m: Mapping[str, np.ndarray | torch.Tensor] | None,
    parents: Sequence[int],
    out_path: str | Path | None,
    *,
    fps: float,
    predicted_from: int | None = None,
    hips: tuple[int, int] | None = None,
    size: int = 512,
    layout: str = "side",
    out_fps: float | None = None,
    frames: slice | Sequence[int] | None = None,
    labels: bool = True,
    antialias: int = 1,
    ground_truth_label: str = "ground truth",
    progress: bool = True,
) -> Path | np.ndarray:
    """Skeleton-only motions (H3.6M-32, CMU-38, any rig): joint positions in metres, Y up.

    ground_truth_m: (T, J, 3); predictions_m: name -> (T, J, 3) on the same timeline (frames
    from ``predicted_from`` on are predicted) or (T', J, 3) forecast-only frames starting at
    ``predicted_from``. hips: (left, right) joint indices to find the facing direction (default:
    the root's first two children; ``hips_of(joint_names)`` finds them by name). Writes .gif/.mp4/.png(strip) or, with ``out_path=None``,
    returns the frames (N, size, P * size, 3) uint8.
    """
    gt = torch.as_tensor(np.asarray(ground_truth_m), dtype=torch.float32)
    if gt.ndim != 3 or gt.shape[-1] != 3 or gt.shape[1] != len(parents):
        raise InputError(f"ground truth positions must be (T, {len(parents)}, 3), got {tuple(gt.shape)}")
    if not torch.isfinite(gt).all():
        raise InputError("ground truth positions contain NaN or Inf")
    t = gt.shape[0]
    n_obs = predicted_from
    is_truth = ground_truth_label == "ground truth"
    colours = MODEL_COLOURS if is_truth else MODEL_COLOURS[1:] + MODEL_COLOURS[:1]
    gt_colour = GROUND_TRUTH_COLOUR if is_truth else MODEL_COLOURS[0]
    layers = [_positions_layer(gt, parents, np.arange(t) >= (t if n_obs is None else n_obs), ground_truth_label, gt_colour)]
    for j, (name, p) in enumerate((predictions_m or {}).items()):
        p = torch.as_tensor(np.asarray(p), dtype=torch.float32)
        if p.ndim != 3 or p.shape[1:] != gt.shape[1:] or not torch.isfinite(p).all():
            raise InputError(f"prediction {name!r} must be finite (T, {gt.shape[1]}, 3) positions, got {tuple(p.shape)}")
        if p.shape[0] == t:
            full, own = p, np.ones(t, bool)
        else:
            if n_obs is None:
                raise InputError(f"prediction {name!r} has {p.shape[0]} frames, not {t}: give predicted_from")
            src = np.clip(np.arange(t) - n_obs, 0, p.shape[0] - 1)
            own = np.arange(t) >= n_obs
            full = torch.where(torch.as_tensor(own)[:, None, None], p[src], gt)
        predicted = own & (np.arange(t) >= (n_obs if n_obs is not None else 0))
        layers.append(_positions_layer(full, parents, predicted, name, colours[j % len(colours)]))
    children = [c for c, q in enumerate(parents) if q == 0]
    left, right = hips if hips is not None else (children[0], children[1]) if len(children) >= 2 else (0, 0)
    layers[0].facing = _hips_facing(gt.numpy(), left, right)

    path = None if out_path is None else check_output_path(out_path)
    if path is not None and path.suffix.lower() == ".png":
        idx, headers = _strip_frames(t, fps, n_obs, THESIS_STRIP_OFFSETS, None)
        cell = (size, (size * 3 // 4) // 2 * 2)
        clip = _prepare(layers, "side", idx, fps, n_obs, cell, smooth_s=0.0, antialias=max(antialias, 2))
        return write_png(_strip(clip, headers, progress, cell), path)
    max_fps = GIF_MAX_FPS if path is not None and path.suffix.lower() == ".gif" else None
    idx, rate = _output_frames(t, fps, out_fps, frames, max_fps)
    clip = _prepare(layers, layout, idx, fps, n_obs, (size, size), antialias=antialias)
    images = _render_clip(clip, labels, progress)
    return images if path is None else write_frames(images, path, rate)
