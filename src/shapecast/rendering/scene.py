"""One rendered panel: shaded bodies on a checkered ground plane with their projected shadow.

Pure functions on tensors; the camera and the floor are fixed per clip (the camera only translates),
so the floor's per-pixel geometry is computed once in ``Stage``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from shapecast.body.mesh import vertex_normals
from shapecast.rendering.camera import Camera
from shapecast.rendering.raster import coverage, interpolate, rasterize

BACKGROUND_TOP = np.array([0.92, 0.94, 0.97])
BACKGROUND_BOTTOM = np.array([0.78, 0.81, 0.86])
FLOOR_LIGHT = np.array([0.86, 0.86, 0.84])
FLOOR_DARK = np.array([0.70, 0.71, 0.71])
TILE_M = 0.5
SHADOW_STRENGTH = 0.45
# Light rays travel down and slightly away from the camera, so shadows fall behind the feet.
KEY_LIGHT_CAMERA = np.array([-0.45, 0.8, -0.4])  # direction *towards* the light, camera axes


def shade_vertices(
    normals: torch.Tensor, albedo: torch.Tensor, light: torch.Tensor, view: torch.Tensor
) -> torch.Tensor:
    """Lambert key light + sky/ground ambient + a small highlight. normals: (V, 3); albedo: (V, 3)
    or (3,); light, view: (3,) unit vectors towards the light and the camera. Returns (V, 3) RGB."""
    diffuse = (normals @ light).clamp(min=0)[:, None]
    sky = (0.5 + 0.5 * normals[:, 1:2]) * 0.30 + 0.18
    half = light + view
    half = half / half.norm()
    spec = (normals @ half).clamp(min=0)[:, None] ** 24 * 0.18
    return (albedo * (sky + 0.62 * diffuse) + spec).clamp(0, 1)


def _floor_depth(camera: Camera, floor_y_m: float) -> np.ndarray:
    """(H, W) camera depth of the floor plane y = floor_y_m through each pixel (inf: none)."""
    rays = camera.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (floor_y_m - camera.eye[1]) / rays[..., 1]
    return np.where(np.isfinite(t) & (t > 0), t, np.inf)


def _filtered_checker(p: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Box-filtered checkerboard: p (N, 2) floor position in tiles, w (N, 1) pixel footprint in
    tiles -> (N, 1) share of dark tile in [0, 1] (no moire towards the horizon)."""
    half = 0.5 * w
    i = 2.0 * ((torch.frac((p - half) * 0.5).abs() - 0.5).abs() - (torch.frac((p + half) * 0.5).abs() - 0.5).abs()) / w
    return 0.5 - 0.5 * i[:, :1] * i[:, 1:]


@dataclass
class Stage:
    """Per-clip constants of a panel: background, floor geometry and the light. The camera keeps
    its orientation and height over the clip, so only the eye's x, z change per frame."""

    height: int
    width: int
    floor_y_m: float
    light_world: np.ndarray  # (3,) unit vector towards the key light
    background: torch.Tensor  # (H/2, W/2, 3): colours are drawn on 2 x 2 pixel blocks
    floor_pixels: torch.Tensor  # (N,) flat indices of the (half-resolution) pixels that see the floor
    floor_tiles: torch.Tensor  # (N, 2) floor hit point minus the eye's x, z, in tiles
    floor_footprint: torch.Tensor  # (N, 1) pixel footprint on the floor, in tiles
    floor_base: torch.Tensor  # (N, 3) colour on a light tile (faded into the background)
    floor_delta: torch.Tensor  # (N, 3) dark minus light tile (faded)
    floor_depth: torch.Tensor  # (H * W,) camera depth of the floor (inf where none)
    _floors: dict = field(default_factory=dict)  # eye bytes -> floor image, for still cameras

    @classmethod
    def build(cls, camera: Camera, floor_y_m: float, target_distance_m: float) -> Stage:
        """``target_distance_m``: horizontal distance from the eye to the body; the floor fades
        into the background over the 6 m behind it."""
        h, w = camera.height, camera.width
        depth = _floor_depth(camera, floor_y_m)
        # Colours on 2 x 2 blocks (see floor_image): a camera of half the resolution.
        camera = Camera(camera.rotation, camera.eye, camera.focal_px / 2, h // 2, w // 2)
        rays = camera.pixel_rays()  # camera depth 1 per unit of ray parameter
        t = _floor_depth(camera, floor_y_m)
        hits = np.isfinite(t)
        offset = np.where(hits[..., None], t[..., None] * rays[..., [0, 2]], 0.0)
        dist = np.linalg.norm(offset, axis=-1)
        fade = np.clip(1.0 - (dist - target_distance_m - 1.0) / 6.0, 0.0, 1.0) ** 1.5
        # Footprint: one pixel at depth t spans t / focal metres, stretched by the grazing angle.
        grazing = np.abs(rays[..., 1]) / np.linalg.norm(rays, axis=-1)
        footprint = np.where(hits, t / camera.focal_px / np.maximum(grazing, 0.05), 1.0) / TILE_M
        v = np.linspace(0, 1, camera.height)[:, None, None]
        background = np.broadcast_to(
            (1 - v) * BACKGROUND_TOP + v * BACKGROUND_BOTTOM, (camera.height, camera.width, 3)
        ).reshape(-1, 3)
        light = KEY_LIGHT_CAMERA @ camera.rotation
        light /= np.linalg.norm(light)
        seen = (hits & (fade > 0)).reshape(-1)
        a = fade.reshape(-1, 1)[seen]
        bg = background[seen]
        f32 = torch.float32
        return cls(
            h,
            w,
            float(floor_y_m),
            light,
            torch.as_tensor(background.reshape(camera.height, camera.width, 3).copy(), dtype=f32),
            torch.as_tensor(np.flatnonzero(seen)),
            torch.as_tensor(offset.reshape(-1, 2)[seen] / TILE_M, dtype=f32),
            torch.as_tensor(np.minimum(footprint.reshape(-1, 1)[seen], 4.0), dtype=f32),
            torch.as_tensor(bg + a * (FLOOR_LIGHT - bg), dtype=f32),
            torch.as_tensor(a * (FLOOR_DARK - FLOOR_LIGHT), dtype=f32),
            torch.as_tensor(depth.reshape(-1), dtype=f32),
        )

    def floor_image(self, eye: np.ndarray) -> torch.Tensor:
        """(H, W, 3) background with the checkered floor seen from ``eye`` (a fresh tensor).

        The floor is evaluated (box-filtered) on 2 x 2 pixel blocks: a quarter of the cost, and
        its soft tile edges hide the blocks."""
        key = np.asarray(eye, np.float64).tobytes()
        image = self._floors.get(key)
        if image is None:
            p = self.floor_tiles + torch.as_tensor(eye[[0, 2]] / TILE_M, dtype=torch.float32)
            half = self.background.clone()
            half.view(-1, 3)[self.floor_pixels] = (
                self.floor_base + _filtered_checker(p, self.floor_footprint) * self.floor_delta
            )
            hh, hw = half.shape[:2]  # each colour to its 2 x 2 block: one strided copy
            image = half.view(hh, 1, hw, 1, 3).expand(hh, 2, hw, 2, 3).reshape(2 * hh, 2 * hw, 3)
            if len(self._floors) > 16:
                self._floors.clear()
            self._floors[key] = image
        return image.clone()


def shadow_mask(
    verts: torch.Tensor, faces: torch.Tensor, camera: Camera, floor_y_m: float, light: np.ndarray, scale: int = 4
) -> tuple[tuple[int, int, int, int], torch.Tensor] | None:
    """Soft shadow: the mesh flattened onto the floor along the light, rasterised at 1/scale
    resolution and blurred. ``faces`` may be a decimated set (``shapecast.body.mesh.cluster_faces``).
    Returns ((y0, y1, x0, x1), values in [0, 1] of that full-resolution box), or None."""
    lt = torch.as_tensor(light, dtype=verts.dtype)
    flat = verts - lt * ((verts[:, 1:2] - floor_y_m) / lt[1])
    flat[:, 1] = floor_y_m + 1e-3
    h, w = camera.height // scale, camera.width // scale
    small = Camera(camera.rotation, camera.eye, camera.focal_px / scale, h, w)
    mask = coverage(small.project(flat), faces, h, w)
    rows, cols = mask.any(1).nonzero(as_tuple=True)[0], mask.any(0).nonzero(as_tuple=True)[0]
    if rows.numel() == 0:
        return None
    y0, y1 = max(int(rows[0]) - 2, 0), min(int(rows[-1]) + 3, h)
    x0, x1 = max(int(cols[0]) - 2, 0), min(int(cols[-1]) + 3, w)
    m = mask[y0:y1, x0:x1].to(torch.float32)[None, None]
    m = F.avg_pool2d(F.pad(m, (1, 1, 1, 1), mode="replicate"), 3, stride=1)
    m = F.interpolate(m, scale_factor=scale, mode="bilinear", align_corners=False)[0, 0]
    box = (y0 * scale, min(y1 * scale, camera.height), x0 * scale, min(x1 * scale, camera.width))
    return box, m[: box[1] - box[0], : box[3] - box[2]]


def render_panel(
    stage: Stage,
    camera: Camera,
    verts: torch.Tensor,
    normals: torch.Tensor | None,
    faces: torch.Tensor,
    albedo: torch.Tensor,
    shadow_faces: torch.Tensor | None = None,
) -> torch.Tensor:
    """One frame of one panel. verts: (V, 3) world metres; normals: (V, 3) unit vertex normals
    (None: from the mesh); faces: (F, 3); albedo: (V, 3) in [0, 1];
    shadow_faces: (F', 3) faces that cast the shadow (a decimated set), None for no shadow.
    Returns (H, W, 3) float RGB in [0, 1]."""
    image = stage.floor_image(camera.eye)
    shadow = (
        None if shadow_faces is None else shadow_mask(verts, shadow_faces, camera, stage.floor_y_m, stage.light_world)
    )
    if shadow is not None:
        (y0, y1, x0, x1), s = shadow
        image[y0:y1, x0:x1] *= 1 - SHADOW_STRENGTH * s[..., None]
    frags = rasterize(camera.project(verts), faces, stage.height, stage.width)
    if frags.pixel.numel():
        normals = vertex_normals(verts, faces) if normals is None else normals
        view = torch.as_tensor(-camera.rotation[2], dtype=verts.dtype)
        light = torch.as_tensor(stage.light_world, dtype=verts.dtype)
        colour = interpolate(frags, faces, shade_vertices(normals, albedo, light, view))
        visible = frags.depth <= stage.floor_depth.view(-1)[frags.pixel] + 0.02  # feet may dip into the floor
        image.view(-1, 3)[frags.pixel[visible]] = colour[visible]
    return image
