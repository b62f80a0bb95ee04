"""The right-hand panel of ``shapecast live`` and its output frame: the fitted body beside the input,
drawn frame by frame from past frames only (``LivePanel``: the skeleton of ``video.panel``, or the
rendering layer's mannequins through ``rendering.live.LiveRenderer``)."""

from __future__ import annotations

import numpy as np
import torch

from shapecast.body.smpl import SMPL_PARENTS, smpl_rest_joints_m
from shapecast.errors import InputError
from shapecast.geometry.rotations_numba import forward_kinematics
from shapecast.video import panel
from shapecast.video.causal_fit import FrameFit

__all__ = ["LivePanel", "ghost_joints", "compose_live_frame"]

_PARENTS = np.array([max(p, 0) for p in SMPL_PARENTS], np.int64)  # the root's unused


class LivePanel:
    """The right-hand panel, drawn frame by frame from past frames only: the fitted body (blue) and
    its forecast's last frame (orange ghost) seen from the camera's side (``panel.SkeletonPainter``),
    following the body's smoothed centre; or, with ``body="mannequin"``, the rendering layer's
    mannequins, the fitted one blue, the forecast orange (``rendering.live.LiveRenderer``: the
    floor and camera made once, at the first body)."""

    def __init__(self, body: str, size: int, follow: float = 0.8):
        if body not in ("skeleton", "mannequin"):
            raise InputError(f"body must be 'skeleton' or 'mannequin', got {body!r}")
        self.body, self.size, self.follow = body, size, follow
        self.painter = panel.SkeletonPainter(1.95, size)  # a 1.7 m body + its head, with margin
        self.centre: np.ndarray | None = None
        self.renderer = None  # the mannequin view's LiveRenderer, made at the first body

    def draw(self, fit: FrameFit, ghost_joints_m: np.ndarray | None, ghost_poses=None, ghost_trans=None) -> np.ndarray:
        """fit: the frame's body; ghost_joints_m (24, 3) / ghost_poses (24, 3), ghost_trans (3,) of the
        forecast's last frame (None: no forecast) -> (size, size, 3) uint8."""
        if self.body == "mannequin" and fit.segment >= 0:
            return self._mannequin(fit, ghost_poses, ghost_trans)
        img = np.full((self.size, self.size, 3), panel.BACKGROUND_RGB, np.uint8)
        if fit.segment < 0:
            return panel.label(img, "no person")
        box = (fit.joints_m.max(axis=0) + fit.joints_m.min(axis=0)) / 2
        self.centre = box if self.centre is None else self.follow * self.centre + (1 - self.follow) * box
        if ghost_joints_m is not None:
            import cv2

            ghost = self.painter.draw(ghost_joints_m, self.centre, panel.PREDICTED_RGB, img.copy())
            img = cv2.addWeighted(img, 0.55, ghost, 0.45, 0.0)  # a translucent ghost
        self.painter.draw(fit.joints_m, self.centre, panel.FITTED_RGB, img)
        return img

    def _mannequin(self, fit: FrameFit, ghost_poses, ghost_trans) -> np.ndarray:
        from shapecast.rendering.live import LiveRenderer

        # The scene (floor, camera) is made at the first body and kept; the camera follows it.
        if self.renderer is None:
            self.renderer = LiveRenderer(fit.betas, self.size)
        self.renderer.betas = np.asarray(fit.betas, np.float32)
        return self.renderer.draw(fit.poses, fit.trans_m, ghost_poses, ghost_trans)


def ghost_joints(forecast: tuple[np.ndarray, np.ndarray], betas: np.ndarray) -> np.ndarray:
    """(24, 3) world joints of the forecast's last frame: SMPL's forward kinematics as one compiled
    pose (``geometry.rotations_numba``; the torch path's first call would import roma, and with it
    torch._dynamo, ~1.5 s of the live start)."""
    poses, trans = forecast
    rest = smpl_rest_joints_m(torch.as_tensor(betas)).double().numpy()
    offsets = np.concatenate([rest[:1], rest[1:] - rest[list(SMPL_PARENTS[1:])]])
    local, glob, joints = np.empty((24, 3, 3)), np.empty((24, 3, 3)), np.empty((24, 3))
    forward_kinematics(np.asarray(poses[-1], np.float64), offsets, _PARENTS, local, glob, joints)
    return (joints + trans[-1]).astype(np.float32)


def compose_live_frame(
    image: np.ndarray, body: np.ndarray, height: int, fit: FrameFit, forecasting: bool, seconds: float
) -> np.ndarray:
    """The output frame: the input image fitted to ``height`` rows beside the panel ``body``, both labelled."""
    left = panel.label(panel.fit_height(image, height).copy(), "live input", (255, 255, 255))
    if fit.segment >= 0:
        text = (
            "fitted"
            + (f" + forecast {seconds:g} s ahead" if forecasting else "")
            + ("" if fit.fitted else " (held: no person)")
        )
        panel.label(body, text)
    return np.ascontiguousarray(panel.compose(left, body))
