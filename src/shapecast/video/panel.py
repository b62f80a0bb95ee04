"""The right-hand panel of ``shapecast video``: the fitted body, then its predicted continuation.

Two ways to draw it:
- ``"mannequin"``: the rendering layer's shaded mesh (``shapecast.rendering.render_frames``, its
  follow camera, observed frames grey and predicted ones blue), the nicer picture, ~11 ms a frame;
- ``"skeleton"``: shaded capsules per bone drawn with OpenCV, seen from the input camera's side
  (the fit's world is the camera's, turned Y up), about 1 ms a frame: what keeps the whole
  pipeline above 10 frames/s on two CPU cores.
The skeleton draws predicted frames in ``PREDICTED_RGB`` (orange), fitted ones in ``FITTED_RGB``
(blue): the rendering layer's first model colour and ground-truth colour, one palette for both.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from shapecast.body.smpl import SMPL_PARENTS
from shapecast.rendering.labels import to_rgb8
from shapecast.rendering.options import GROUND_TRUTH_COLOUR, MODEL_COLOURS

FITTED_RGB = to_rgb8(GROUND_TRUTH_COLOUR)
PREDICTED_RGB = to_rgb8(MODEL_COLOURS[0])
BACKGROUND_RGB = (238, 240, 244)
_BONE_RADIUS_M = {12: 0.05, 15: 0.07, 3: 0.08, 6: 0.08, 9: 0.08}  # child joint -> radius; else 0.035
_BONES = np.array(
    [(q, j) for j, q in enumerate(SMPL_PARENTS) if q >= 0 and j not in (22, 23)]
).T  # (2, 21) parent, child
_BONE_RADII_M = np.array([_BONE_RADIUS_M.get(j, 0.035) for j in _BONES[1]])


def compose(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Side by side (same height, widths made even for yuv420p)."""
    out = np.concatenate([left, right], axis=1)
    h, w = out.shape[:2]
    return out[: h - h % 2, : w - w % 2]


def fit_height(frame: np.ndarray, height: int) -> np.ndarray:
    """Resize an (H, W, 3) frame to ``height`` rows keeping its aspect ratio."""
    import cv2

    h, w = frame.shape[:2]
    if h == height:
        return frame
    # Area averaging only where bilinear would alias (shrinking past half); it costs 4x (1.7 ms at 576 -> 480).
    interpolation = cv2.INTER_AREA if height < h / 2 else cv2.INTER_LINEAR
    return cv2.resize(frame, (max(2, round(w * height / h)), height), interpolation=interpolation)


def label(frame: np.ndarray, text: str, rgb=(40, 40, 40)) -> np.ndarray:
    import cv2

    scale = max(frame.shape[0] / 720, 0.35)
    cv2.putText(
        frame,
        text,
        (int(12 * scale), int(34 * scale)),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.9 * scale,
        rgb,
        max(1, int(2 * scale)),
        cv2.LINE_AA,
    )
    return frame


class SkeletonPainter:
    """Perspective view from +Z (the input camera's side) of SMPL joints in the Y-up world, from a
    camera that follows the (smoothed) centre of the body's box at a distance that frames it."""

    def __init__(self, body_extent_m: float, size: int, fov_deg: float = 40.0):
        self.size = size
        self.f = 0.5 * size / np.tan(np.radians(fov_deg) / 2)
        # Far enough that a body of this extent (in any direction: it may lean towards the camera)
        # fills about 80 % of the view from its nearest point.
        self.distance = 0.62 * body_extent_m / np.tan(np.radians(fov_deg) / 2) + 0.5 * body_extent_m

    def project(self, joints_m: np.ndarray, centre_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(24, 3) joints, (3,) look-at point -> pixel xy (24, 2) and depth (24,)."""
        rel = joints_m - (centre_m + [0.0, 0.0, self.distance])
        depth = -rel[:, 2]
        xy = np.stack([self.f * rel[:, 0] / depth, -self.f * rel[:, 1] / depth], axis=1) + self.size / 2
        return xy, depth

    def draw(self, joints_m: np.ndarray, centre_m: np.ndarray, rgb, canvas: np.ndarray | None = None) -> np.ndarray:
        """Draw one body (24, 3) onto ``canvas`` (or a fresh background), nearest bones last."""
        import cv2

        img = np.full((self.size, self.size, 3), BACKGROUND_RGB, np.uint8) if canvas is None else canvas
        xy, depth = self.project(joints_m, centre_m)
        base = np.asarray(rgb, np.float64)
        p, c = _BONES
        order = np.argsort(-(depth[c] + depth[p]), kind="stable")  # farthest first
        p, c = p[order], c[order]
        r_px = np.maximum(2, (self.f * _BONE_RADII_M[order] / np.maximum(depth[c], 0.1)).astype(int))
        # Nearer bones lighter: a cheap depth cue.
        near, far = depth.min(), depth.max()
        shade = 0.75 + 0.35 * (far - 0.5 * (depth[p] + depth[c])) / max(far - near, 1e-6)
        colours = np.clip(base * shade[:, None], 0, 255).astype(int).tolist()
        px = np.round(xy).astype(int).tolist()
        for a, b, r, colour in zip(p.tolist(), c.tolist(), r_px.tolist(), colours):
            cv2.line(img, px[a], px[b], colour, 2 * r, cv2.LINE_AA)
            cv2.circle(img, px[b], r, colour, -1, cv2.LINE_AA)
        head_px = max(3, int(self.f * 0.1 / max(depth[15], 0.1)))
        cv2.circle(img, px[15], head_px, base.astype(int).tolist(), -1, cv2.LINE_AA)
        return img


def _smooth_follow(points: np.ndarray, valid: np.ndarray, width: int = 9) -> np.ndarray:
    """(T, 3) points, invalid ones replaced by the nearest valid, then a moving average."""
    out = points.copy()
    idx = np.flatnonzero(valid)
    if idx.size:
        out = out[idx[np.abs(np.arange(len(out))[:, None] - idx).argmin(1)]]
    padded = np.pad(out, ((width // 2, width // 2), (0, 0)), mode="edge")
    kernel = np.ones(width) / width
    return np.stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(out.shape[1])], axis=1)


def skeleton_panels(
    joints_m: np.ndarray, predicted: np.ndarray, visible: np.ndarray, size: int, overlay_m: np.ndarray | None = None
) -> Iterator[np.ndarray]:
    """Frames (size, size, 3) of SMPL joints (T, 24, 3), drawn one at a time (long clips never sit in
    memory): fitted in blue, ``predicted`` (T,) in orange; frames with ``visible`` False are left
    empty. ``overlay_m`` (T, 24, 3) with NaN where absent: a second (predicted) body drawn over the
    first (sliding forecasts)."""
    shown = joints_m[visible] if visible.any() else joints_m
    extent = float(np.median(np.ptp(shown, axis=1).max(axis=1))) if len(shown) else 1.7
    painter = SkeletonPainter(max(extent, 1.2) + 0.25, size)  # + the head above its joint
    box_centre = (joints_m.max(axis=1) + joints_m.min(axis=1)) / 2
    centre = _smooth_follow(box_centre, visible)
    for t in range(joints_m.shape[0]):
        img = np.full((size, size, 3), BACKGROUND_RGB, np.uint8)
        if visible[t]:
            painter.draw(joints_m[t], centre[t], PREDICTED_RGB if predicted[t] else FITTED_RGB, img)
        if overlay_m is not None and np.isfinite(overlay_m[t]).all():
            painter.draw(overlay_m[t], centre[t], PREDICTED_RGB, img)
        yield img
