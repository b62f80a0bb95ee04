"""Pinhole cameras that keep the bodies in view: a fixed orientation, a target that follows the
reference body (or stays put when it hardly travels), and a distance that fits every frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

UP = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class Camera:
    """World -> camera: ``p_cam = rotation @ (p - eye)`` with camera axes x right, y up, z forward.

    rotation: (3, 3) rows are the camera's right, up and forward directions in world coordinates.
    eye: (3,) position in metres. focal_px: focal length in pixels for a ``height`` x ``width`` image.
    """

    rotation: np.ndarray
    eye: np.ndarray
    focal_px: float
    height: int
    width: int

    def project(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) world points -> (..., 3): pixel x (right), pixel y (down), depth (metres)."""
        rot = torch.as_tensor(self.rotation, dtype=points.dtype, device=points.device)
        eye = torch.as_tensor(self.eye, dtype=points.dtype, device=points.device)
        cam = (points - eye) @ rot.T
        z = cam[..., 2].clamp(min=1e-6)
        x = self.width / 2 + self.focal_px * cam[..., 0] / z
        y = self.height / 2 - self.focal_px * cam[..., 1] / z
        return torch.stack([x, y, cam[..., 2]], dim=-1)

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) world directions through the pixel centres (not normalised; camera z = 1)."""
        xs = (np.arange(self.width) + 0.5 - self.width / 2) / self.focal_px
        ys = -(np.arange(self.height) + 0.5 - self.height / 2) / self.focal_px
        gx, gy = np.meshgrid(xs, ys)
        cam = np.stack([gx, gy, np.ones_like(gx)], axis=-1)
        return cam @ self.rotation  # rows of rotation are the camera axes in world coordinates


def look_rotation(forward: np.ndarray) -> np.ndarray:
    """(3, 3) camera rotation looking along ``forward`` with world Y up."""
    f = forward / np.linalg.norm(forward)
    right = np.cross(f, UP)
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    return np.stack([right, up, f])


def facing_direction(root_rotmats: np.ndarray) -> np.ndarray:
    """Mean horizontal facing direction (3,) of SMPL root rotations (T, 3, 3): where +Z points."""
    f = root_rotmats[:, :, 2].mean(axis=0)
    f[1] = 0.0
    n = np.linalg.norm(f)
    return f / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with edge padding (sigma in frames)."""
    if sigma <= 0 or len(x) < 2:
        return x
    r = int(3 * sigma)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    padded = np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)])
    return np.stack([np.convolve(padded[:, i], k, mode="valid") for i in range(x.shape[1])], axis=1)


def follow_cameras(
    references_m: list[np.ndarray],
    points_m: list[np.ndarray],
    facing: np.ndarray,
    floor_y_m: float,
    size: tuple[int, int],
    fps: float,
    azimuth_deg: float = 30.0,
    elevation_deg: float = 12.0,
    fov_deg: float = 35.0,
    still_below_m: float = 0.6,
    smooth_s: float = 0.5,
    margin: float = 0.84,
) -> list[list[Camera]]:
    """Cameras for P panels, one per frame each, with one orientation and distance for all.

    references_m: per panel (T, 3), the point its camera follows (its body's centre); points_m:
    per panel (T, N, 3) points that must stay in view. The cameras look at the bodies from
    ``azimuth_deg`` to the left of ``facing`` (the ground truth's facing direction), slightly
    from above. A reference that travels less than ``still_below_m`` gets a still camera (the first
    panel's, if that one is still too), one
    that travels more follows it smoothed over ``smooth_s`` seconds (0: exactly). The distance is
    the smallest that keeps every point inside ``margin`` of the image.
    """
    height, width = size
    top = max(float(p[..., 1].max()) for p in points_m)
    targets, still = [], []
    for ref in references_m:
        centre = np.array(ref, dtype=float)
        travel = np.linalg.norm(centre[:, [0, 2]] - centre[:, [0, 2]].mean(0), axis=1).max()
        still.append(travel < still_below_m)
        centre = (
            np.repeat(centre.mean(0, keepdims=True), len(centre), 0) if still[-1] else _smooth(centre, smooth_s * fps)
        )
        centre[:, 1] = 0.5 * (floor_y_m + top)
        targets.append(centre)
    # Bodies that stay put beside a ground truth that stays put share its view exactly.
    targets = [targets[0] if still[0] and s else t for t, s in zip(targets, still)]
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    ca, sa = math.cos(a), math.sin(a)
    # The facing direction turned about +Y by the azimuth: the camera stands in front of the body.
    toward_camera = np.array([ca * facing[0] + sa * facing[2], 0.0, -sa * facing[0] + ca * facing[2]])
    toward_camera = math.cos(e) * toward_camera + math.sin(e) * UP
    rotation = look_rotation(-toward_camera)
    focal = (height / 2) / math.tan(math.radians(fov_deg) / 2)
    # A point at camera coordinates (x, y, z) around the target projects inside the margin when
    # |x| / (d + z) <= margin * (W / 2) / focal (same for y), so d >= |x| / tan_x - z.
    tan_x, tan_y = margin * width / 2 / focal, margin * height / 2 / focal
    distance = 0.5
    for p, c in zip(points_m, targets):
        cam = (p - c[:, None]) @ rotation.T
        need = np.maximum(np.abs(cam[..., 0]) / tan_x, np.abs(cam[..., 1]) / tan_y) - cam[..., 2]
        distance = max(distance, float(need.max()))
    return [
        [Camera(rotation, c + distance * toward_camera, focal, height, width) for c in centre] for centre in targets
    ]
