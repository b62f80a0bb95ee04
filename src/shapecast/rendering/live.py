"""``LiveRenderer``: one stream's mannequin panel, drawn frame by frame with the scene made once.

``render_frames`` on one frame builds the floor geometry and the camera anew on every call (15-40
ms on this CPU). A stream shows one person in one place, so the renderer sets up the scene at its
first frame, as ``render_frames`` would for that frame (the same camera and floor: the first
frame is the same image), and keeps it: the camera keeps that orientation, distance and height,
and stands still (its floor image is then drawn once) until the body's centre is more than
``recentre_m`` from the point it looks at, when it moves to look at the body again; the floor stays
at the first frame's soles. Per frame only the bodies' vertices are computed and drawn.
"""

from __future__ import annotations

import numpy as np

from shapecast.data.motion import Motion
from shapecast.rendering.camera import Camera
from shapecast.rendering.layers import Layer, motion_layers
from shapecast.rendering.loop import Clip, _draw, prepare
from shapecast.rendering.options import RenderOptions
from shapecast.threads import torch_threads

__all__ = ["LiveRenderer"]


def _two_frame(poses, trans, betas, predicted_poses=None, predicted_trans=None) -> Motion:
    """A clip whose frame 1 is "predicted": frame 0 the body (poses (24, 3), trans (3,)), frame 1 the
    prediction (default: the body again)."""
    later = (poses, trans) if predicted_poses is None else (predicted_poses, predicted_trans)
    return Motion(poses=np.stack([poses, later[0]]), betas=betas, trans=np.stack([trans, later[1]]), predicted_from=1)


class LiveRenderer:
    """The mannequin of ``betas`` (10,) (the fitted body, in the ground truth's colour) and its
    forecast (the first model's colour) overlaid in one ``size`` x ``size`` panel, as
    ``render_frames(now, {"forecast": ...}, body="mannequin", layout="overlay", frames=[1], labels=False)``
    draws them; ``draw`` per frame. ``betas`` may be changed between frames (a shape estimate
    refined as the stream goes on): the scene stays."""

    def __init__(self, betas, size: int = 512, azimuth_deg: float = 30.0, recentre_m: float = 0.5):
        self.betas = np.asarray(betas, np.float32).reshape(10)
        self.opts = RenderOptions(size=size, body="mannequin", layout="overlay", labels=False, azimuth_deg=azimuth_deg)
        self.size, self.recentre_m = size, recentre_m
        self._clip: Clip | None = None
        self._offset_m: np.ndarray | None = None  # (3,) eye minus the looked-at centre (y: the eye's height)
        self._looked_at: np.ndarray | None = None  # (3,) that centre (y 0)

    @property
    def camera(self) -> Camera | None:
        """The camera of the latest frame (None before the first)."""
        return None if self._clip is None else self._clip.cameras[0][0]

    def _layers(self, poses, trans, ghost_poses, ghost_trans) -> list[Layer]:
        now = _two_frame(poses, trans, self.betas)
        preds = (
            {} if ghost_poses is None else {"forecast": _two_frame(poses, trans, self.betas, ghost_poses, ghost_trans)}
        )
        return motion_layers(now, preds, self.opts)[0]

    @staticmethod
    def _centre(layer: Layer) -> np.ndarray:
        """(3,) the body's centre at frame 1, the point ``prepare`` has the camera follow."""
        v = layer.vertices(np.array([1]))[0][0]
        return v[:: max(1, v.shape[0] // 3000)].mean(0).cpu().numpy()

    def draw(self, poses, trans, ghost_poses=None, ghost_trans=None) -> np.ndarray:
        """poses (24, 3) axis-angle, trans (3,) metres: the body; ghost_poses, ghost_trans: the
        forecast's frame to show (None: none) -> (size, size, 3) uint8."""
        with torch_threads(1):  # small tensors: a second intra-op thread only spins
            layers = self._layers(poses, trans, ghost_poses, ghost_trans)
            if self._clip is None:
                # fps: only prepare's camera smoothing reads it, and one frame is not smoothed.
                self._clip = prepare(
                    layers, "overlay", np.array([1]), 25.0, 1, (self.size, self.size), azimuth_deg=self.opts.azimuth_deg
                )
                self._looked_at = self._centre(layers[0]) * np.array([1.0, 0.0, 1.0])
                self._offset_m = self._clip.cameras[0][0].eye - self._looked_at
            else:
                centre = self._centre(layers[0]) * np.array([1.0, 0.0, 1.0])
                if np.linalg.norm(centre - self._looked_at) > self.recentre_m:
                    cam = self._clip.cameras[0][0]
                    self._looked_at = centre
                    self._clip.cameras = [
                        [Camera(cam.rotation, centre + self._offset_m, cam.focal_px, cam.height, cam.width)]
                    ]
            self._clip.panels = [layers]
            return _draw(self._clip, 0, 0)

    def reset(self) -> None:
        """Set the scene up again at the next frame (a new person or place)."""
        self._clip, self._offset_m, self._looked_at = None, None, None
