"""The z-buffer rasteriser against independent references: matplotlib's point-in-polygon test,
exact areas, ray-plane depths and a hand-made occlusion case."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from matplotlib.path import Path as PolyPath

from shapecast.rendering.camera import Camera, look_rotation
from shapecast.rendering.raster import coverage, rasterize

H, W = 48, 64


def _screen(xy, z=2.0):
    xy = torch.as_tensor(xy, dtype=torch.float32)
    return torch.cat([xy, torch.full((len(xy), 1), float(z))], dim=1)


def _centres():
    ys, xs = np.mgrid[0:H, 0:W]
    return np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_triangle_coverage_matches_point_in_polygon(seed):
    rng = np.random.default_rng(seed)
    tri = rng.uniform([-5, -5], [W + 5, H + 5], (3, 2))
    # Clockwise on the y-down screen = front facing: order it so, then the culled copy is empty.
    area = (tri[1, 0] - tri[0, 0]) * (tri[2, 1] - tri[0, 1]) - (tri[2, 0] - tri[0, 0]) * (tri[1, 1] - tri[0, 1])
    if area > 0:
        tri = tri[[0, 2, 1]]
    frags = rasterize(_screen(tri), torch.tensor([[0, 1, 2]]), H, W)
    inside = PolyPath(tri).contains_points(_centres(), radius=1e-9).reshape(H, W)
    # Pixel centres within 1e-3 px of an edge may go either way.
    got = frags.mask.numpy()
    disagree = got != inside
    near_edge = np.zeros_like(disagree)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        p, q = tri[a], tri[b]
        c = _centres()
        d = np.abs((q[0] - p[0]) * (c[:, 1] - p[1]) - (q[1] - p[1]) * (c[:, 0] - p[0])) / np.linalg.norm(q - p)
        near_edge |= (d < 1e-3).reshape(H, W)
    assert not (disagree & ~near_edge).any()
    assert inside.sum() > 0 or got.sum() == 0
    # Back faces are culled, and drawn when culling is off.
    back = rasterize(_screen(tri[[0, 2, 1]]), torch.tensor([[0, 1, 2]]), H, W)
    assert back.pixel.numel() == 0
    assert torch.equal(coverage(_screen(tri[[0, 2, 1]]), torch.tensor([[0, 1, 2]]), H, W), frags.mask)


def test_shared_edges_leave_no_cracks():
    """A fan of thin triangles around a centre tiles a polygon: every centre inside is covered."""
    rng = np.random.default_rng(3)
    angles = np.sort(rng.uniform(0, 2 * np.pi, 40))
    ring = np.stack([32 + 20 * np.cos(angles), 24 + 20 * np.sin(angles)], axis=1)
    verts = np.vstack([[[32.3, 24.1]], ring])
    faces = [[0, 1 + (i + 1) % 40, 1 + i] for i in range(40)]  # clockwise on screen
    frags = rasterize(_screen(verts), torch.tensor(faces), H, W)
    inside = PolyPath(ring).contains_points(_centres()).reshape(H, W)
    assert (frags.mask.numpy() >= inside).all()
    assert frags.mask.sum().item() <= inside.sum() + 4 * 40  # only edge-touching extras


@pytest.mark.parametrize("near_first", [False, True])
def test_nearer_triangle_wins_and_barycentrics_interpolate(near_first):
    big = _screen([[-10, -10], [3 * W, -10], [-10, 3 * H]], 5.0)  # covers the image, far
    small = _screen([[10, 10], [10, 40], [60, 10]], 1.0)  # near
    v = torch.cat([small, big] if near_first else [big, small])
    f = torch.tensor([[0, 1, 2], [3, 4, 5]])
    frags = rasterize(v, f, H, W, cull_backfaces=False)
    assert frags.pixel.numel() == H * W
    face = torch.empty(H * W, dtype=torch.long)
    face[frags.pixel] = frags.face
    face = face.view(H, W)
    small_id, big_id = (0, 1) if near_first else (1, 0)
    assert face[12, 12] == small_id and face[45, 60] == big_id
    assert torch.allclose(frags.bary.sum(1), torch.ones(len(frags.pixel)), atol=1e-5)
    # Barycentric weights reproduce the pixel centre from the face's vertices.
    corners = v[f[frags.face]][..., :2]
    centre = (frags.bary[..., None] * corners).sum(1)
    expected = torch.stack([frags.pixel % W, frags.pixel // W], 1).float() + 0.5
    assert torch.allclose(centre, expected, atol=1e-3)


def test_perspective_correct_depth_of_a_tilted_plane():
    """A square on the plane z = 3 + 0.5 y seen by a pinhole camera: each pixel's depth equals the
    ray-plane intersection, which screen-linear interpolation would get wrong."""
    cam = Camera(look_rotation(np.array([0.0, 0.0, 1.0])), np.zeros(3), 40.0, H, W)
    corners = torch.tensor([[-1.0, -1, 2.5], [1, -1, 2.5], [1, 1, 3.5], [-1, 1, 3.5]])
    # World y up, camera looking +z from the origin: this winding faces the camera.
    faces = torch.tensor([[0, 2, 1], [0, 3, 2]])
    proj = cam.project(corners)
    frags = rasterize(proj, faces, H, W)
    if frags.pixel.numel() == 0:
        faces = faces[:, [0, 2, 1]]
        frags = rasterize(proj, faces, H, W)
    assert frags.pixel.numel() > 200
    rays = torch.as_tensor(cam.pixel_rays().reshape(-1, 3), dtype=torch.float32)[frags.pixel]
    # Point on the ray: t * ray (camera depth t); plane: z = 3 + 0.5 y  ->  t = 3 / (rz - 0.5 ry).
    expected = 3.0 / (rays[:, 2] - 0.5 * rays[:, 1])
    assert torch.allclose(frags.depth, expected, rtol=1e-4)


def test_deterministic_and_device_agnostic_shapes():
    rng = np.random.default_rng(0)
    v = torch.as_tensor(
        np.c_[rng.uniform(0, W, (60, 1)), rng.uniform(0, H, (60, 1)), rng.uniform(1, 3, (60, 1))], dtype=torch.float32
    )
    f = torch.as_tensor(rng.integers(0, 60, (80, 3)))
    a = rasterize(v, f, H, W, cull_backfaces=False)
    b = rasterize(v, f, H, W, cull_backfaces=False)
    assert torch.equal(a.pixel, b.pixel) and torch.equal(a.face, b.face) and torch.equal(a.bary, b.bary)
    empty = rasterize(v[:0], f[:0], H, W)
    assert empty.pixel.numel() == 0 and empty.mask.shape == (H, W)


def _posed_mannequin_on_screen(size: int = 256):
    """The mannequin (48k faces) posed and projected by a camera that frames it: a real workload."""
    from shapecast.body.mesh import MannequinBody

    body = MannequinBody()
    pose = np.random.default_rng(4).normal(0, 0.3, (1, 24, 3)).astype(np.float32)
    verts = body.vertices(pose, np.zeros((1, 3), np.float32))[0]
    eye = np.array([0.8, 0.4, 2.6])
    cam = Camera(look_rotation(-eye), eye, 1.2 * size, size, size)
    return cam.project(verts), body.faces


def test_cpu_kernel_matches_the_tensor_rasteriser():
    """The CPU loop and the vectorised torch path (other devices) compute the same edge functions
    and keys: the same covered pixels, the same winning faces except where two surfaces of the
    mannequin meet at (numerically) equal depth, and the same barycentrics."""
    from shapecast.rendering.raster import _rasterize_torch

    pv, faces = _posed_mannequin_on_screen()
    cpu = rasterize(pv, faces, 256, 256)
    ref = _rasterize_torch(pv, faces, 256, 256, True, 1e-3, True)
    assert cpu.pixel.numel() > 5000 and torch.equal(cpu.pixel, ref.pixel)
    same = cpu.face == ref.face
    assert float(same.float().mean()) > 0.999
    assert torch.allclose(cpu.bary[same], ref.bary[same], atol=2e-3) and torch.allclose(
        cpu.depth[same], ref.depth[same], atol=1e-3
    )  # metres
    cov = _rasterize_torch(pv, faces, 256, 256, False, 1e-3, False)
    assert torch.equal(coverage(pv, faces, 256, 256), cov.mask)


def test_interpolate_weights_vertex_values_by_the_barycentrics():
    from shapecast.rendering.raster import interpolate

    pv, faces = _posed_mannequin_on_screen(128)
    frags = rasterize(pv, faces, 128, 128)
    values = torch.as_tensor(np.random.default_rng(5).uniform(0, 1, (pv.shape[0], 3)), dtype=torch.float32)
    corners = values[faces[frags.face]]  # (P, 3 corners, 3 channels)
    expected = (corners * frags.bary[..., None]).sum(dim=1)
    assert torch.allclose(interpolate(frags, faces, values), expected, atol=1e-6)
    # Pixel x times depth (f X + c Z) and depth are linear in the camera's space, so interpolated
    # they give back each fragment's pixel centre.
    screen = torch.stack([pv[:, 0] * pv[:, 2], pv[:, 1] * pv[:, 2], pv[:, 2]], dim=1)
    s = interpolate(frags, faces, screen)
    centre = torch.stack([frags.pixel % 128, frags.pixel // 128], 1).float() + 0.5
    assert torch.allclose(s[:, :2] / s[:, 2:], centre, atol=0.05)  # pixels; float32 edge functions near an edge
