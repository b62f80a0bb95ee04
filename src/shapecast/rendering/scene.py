"""One rendered panel: shaded bodies on a checkered ground plane with their projected shadow.

Pure functions on tensors; the camera and the floor are fixed per clip (the camera only translates),
so the floor's per-pixel geometry is computed once in ``Stage``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from shapecast.rendering.camera import Camera
from shapecast.rendering.raster import coverage, rasterize

BACKGROUND_TOP = np.array([0.92, 0.94, 0.97])
BACKGROUND_BOTTOM = np.array([0.78, 0.81, 0.86])
FLOOR_LIGHT = np.array([0.86, 0.86, 0.84])
FLOOR_DARK = np.array([0.70, 0.71, 0.71])
TILE_M = 0.5
SHADOW_STRENGTH = 0.45
# Light rays travel down and slightly away from the camera, so shadows fall behind the feet.
KEY_LIGHT_CAMERA = np.array([-0.45, 0.8, -0.4])  # direction *towards* the light, camera axes


def vertex_normals(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """verts: (V, 3), faces: (F, 3) -> (V, 3) area-weighted unit normals."""
    a, b, c = (verts.index_select(0, faces[:, k]) for k in range(3))
    n = torch.linalg.cross(b - a, c - a)
    out = torch.zeros_like(verts)
    for k in range(3):
        out.index_add_(0, faces[:, k], n)
    return out / out.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def shade_vertices(normals: torch.Tensor, albedo: torch.Tensor, light: torch.Tensor, view: torch.Tensor) -> torch.Tensor:
    """Lambert key light + sky/ground ambient + a small highlight. normals: (V, 3); albedo: (V, 3)
    or (3,); light, view: (3,) unit vectors towards the light and the camera. Returns (V, 3) RGB."""
    diffuse = (normals @ light).clamp(min=0)[:, None]
    sky = (0.5 + 0.5 * normals[:, 1:2]) * 0.30 + 0.18
    half = light + view
    half = half / half.norm()
    spec = (normals @ half).clamp(min=0)[:, None] ** 24 * 0.18
    return (albedo * (sky + 0.62 * diffuse) + spec).clamp(0, 1)


@dataclass
class Stage:
    """Per-clip constants of a panel: background, floor geometry and the light."""

    height: int
    width: int
    floor_y_m: float
    rotation: np.ndarray
    light_world: np.ndarray
    background: torch.Tensor  # (H, W, 3)
    floor_pixels: torch.Tensor  # (N,) flat indices of the pixels that see the floor
    floor_offset_xz: torch.Tensor  # (N, 2): floor hit point minus the eye's x, z
    floor_fade: torch.Tensor  # (N, 1) floor opacity: 1 near, 0 far
    floor_depth: torch.Tensor  # (H * W,) camera depth of the floor (inf where none)
    _cache: tuple = (None, None)  # (eye, image) of the last floor drawn

    @classmethod
    def build(cls, camera: Camera, floor_y_m: float, radius_m: float, target_distance_m: float) -> "Stage":
        """``radius_m``: size of the scene around the target; ``target_distance_m``: horizontal
        distance from the eye to the target (the floor fades out behind it)."""
        h, w = camera.height, camera.width
        rays = camera.pixel_rays()  # camera depth 1 per unit of ray parameter
        eye_y = camera.eye[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (floor_y_m - eye_y) / rays[..., 1]
        hits = np.isfinite(t) & (t > 0)
        t = np.where(hits, t, np.inf)
        offset = np.where(hits[..., None], t[..., None] * rays[..., [0, 2]], 0.0)
        dist = np.linalg.norm(offset, axis=-1)
        fade = np.clip(1.0 - (dist - target_distance_m) / (4.0 * max(radius_m, 0.5)), 0.0, 1.0) ** 1.5
        v = np.linspace(0, 1, h)[:, None, None]
        background = (1 - v) * BACKGROUND_TOP + v * BACKGROUND_BOTTOM
        light = KEY_LIGHT_CAMERA @ camera.rotation
        light /= np.linalg.norm(light)
        if light[1] < 0.3:  # keep the sun high enough for short shadows
            light[1] = 0.3
            light /= np.linalg.norm(light)
        f32 = torch.float32
        seen = (hits & (fade > 0)).reshape(-1)
        return cls(
            h, w, float(floor_y_m), camera.rotation, light,
            torch.as_tensor(np.broadcast_to(background, (h, w, 3)).copy(), dtype=f32),
            torch.as_tensor(np.flatnonzero(seen)), torch.as_tensor(offset.reshape(-1, 2)[seen], dtype=f32),
            torch.as_tensor(fade.reshape(-1, 1)[seen], dtype=f32), torch.as_tensor(t.reshape(-1), dtype=f32),
        )  # fmt: skip

    def floor_image(self, eye: np.ndarray) -> torch.Tensor:
        """(H, W, 3) background with the checkered floor seen from ``eye`` (a fresh copy)."""
        if self._cache[0] is None or not np.array_equal(self._cache[0], eye):
            xz = self.floor_offset_xz + torch.as_tensor(eye[[0, 2]], dtype=torch.float32)
            odd = torch.floor(xz / TILE_M).sum(-1, keepdim=True).remainder(2)
            light, dark = (torch.as_tensor(c, dtype=torch.float32) for c in (FLOOR_LIGHT, FLOOR_DARK))
            floor = light + odd * (dark - light)
            image = self.background.clone().view(-1, 3)
            image[self.floor_pixels] += self.floor_fade * (floor - image[self.floor_pixels])
            self._cache = (eye.copy(), image.view(self.height, self.width, 3))
        return self._cache[1].clone()


def shadow_mask(
    verts: torch.Tensor, faces: torch.Tensor, camera: Camera, floor_y_m: float, light: np.ndarray, scale: int = 2
) -> torch.Tensor:
    # ``faces`` may be a decimated set (see ``shapecast.body.mesh.cluster_faces``): the shadow is blurred.
    """(H, W) soft shadow in [0, 1]: the mesh flattened onto the floor along the light, rasterised
    at 1/scale resolution and blurred."""
    lt = torch.as_tensor(light, dtype=verts.dtype)
    flat = verts - lt * ((verts[:, 1:2] - floor_y_m) / lt[1])
    flat[:, 1] = floor_y_m + 1e-3
    h, w = camera.height // scale, camera.width // scale
    small = Camera(camera.rotation, camera.eye, camera.focal_px / scale, h, w)
    mask = coverage(small.project(flat), faces, h, w)
    m = mask.to(torch.float32)[None, None]
    m = F.avg_pool2d(F.pad(m, (2, 2, 2, 2), mode="replicate"), 5, stride=1)
    m = F.interpolate(m, size=(camera.height, camera.width), mode="bilinear", align_corners=False)
    return m[0, 0]


def render_panel(
    stage: Stage,
    camera: Camera,
    verts: torch.Tensor,
    faces: torch.Tensor,
    albedo: torch.Tensor,
    shadow_faces: torch.Tensor | None = None,
) -> torch.Tensor:
    """One frame of one panel. verts: (V, 3) world metres; faces: (F, 3); albedo: (V, 3) in [0, 1];
    shadow_faces: (F', 3) faces that cast the shadow (a decimated set), None for no shadow.
    Returns (H, W, 3) float RGB in [0, 1]."""
    image = stage.floor_image(camera.eye)
    if shadow_faces is not None:
        s = shadow_mask(verts, shadow_faces, camera, stage.floor_y_m, stage.light_world)
        image = image * (1 - SHADOW_STRENGTH * s[..., None])
    frags = rasterize(camera.project(verts), faces, stage.height, stage.width)
    visible = frags.depth <= stage.floor_depth.view(-1)[frags.pixel] + 0.02  # feet may dip into the floor
    pixel, face, bary = frags.pixel[visible], frags.face[visible], frags.bary[visible]
    if pixel.numel():
        normals = vertex_normals(verts, faces)
        view = torch.as_tensor(-camera.rotation[2], dtype=verts.dtype)
        light = torch.as_tensor(stage.light_world, dtype=verts.dtype)
        colour = shade_vertices(normals, albedo, light, view)
        corners = colour.index_select(0, faces.index_select(0, face).reshape(-1)).view(-1, 3, 3)
        image.view(-1, 3)[pixel] = (corners * bary[..., None]).sum(dim=1)
    return image
