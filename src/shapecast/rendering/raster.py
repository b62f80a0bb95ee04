"""A z-buffer triangle rasteriser: no display, no GPU, no OpenGL needed.

Each triangle becomes three edge functions ``e_k(x, y) = A_k x + B_k y + C_k`` (the edge opposite
vertex k), signed so that inside means all three >= 0; ``e_k / sum(e)`` are the screen-space
barycentric weights. Every pixel centre of each triangle's bounding box is tested, so the work is
the boxes' area plus a little per triangle. The nearest fragment per pixel wins by int64 keys
packing (depth, face), which also makes the result deterministic (equal depths go to the lower
face). Neighbouring triangles evaluate a shared edge with exactly negated coefficients, so meshes
render without cracks.

Two implementations of the same arithmetic: on the CPU a compiled per-triangle loop (numba; it
releases the GIL, so render threads run in parallel), about 5x faster than the vectorised torch
version, which runs on other devices (all boxes' pixels enumerated at once with
``repeat_interleave``, the winner per pixel by one ``scatter_reduce``). Tests hold them equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import torch

_FACE_BITS = 24  # up to 16.7 M faces per draw
_DEPTH_SCALE = np.float32(2.0**38 / 1000.0)  # depth quantum ~4 nm over 0..1000 m
_MAX_DEPTH_Q = np.float32(2.0**38 - 1)
_EMPTY = torch.iinfo(torch.int64).max
_MAX_CANDIDATES = 2_000_000  # pixel tests per chunk; bounds memory for big triangles


@dataclass
class Fragments:
    """Visible surface of an ``height`` x ``width`` image, listed only at the covered pixels.

    pixel: (P,) flat pixel index ``y * width + x``, increasing. face: (P,) index into the faces
    given to ``rasterize``. bary: (P, 3) perspective-correct barycentric weights of the face's
    three vertices. depth: (P,) camera-space depth in the scene's unit.
    """

    height: int
    width: int
    pixel: torch.Tensor
    face: torch.Tensor
    bary: torch.Tensor | None = None
    depth: torch.Tensor | None = None

    @property
    def mask(self) -> torch.Tensor:
        """(H, W) bool: covered pixels."""
        m = torch.zeros(self.height * self.width, dtype=torch.bool, device=self.pixel.device)
        m[self.pixel] = True
        return m.view(self.height, self.width)


def _box_fragments(coef: list[torch.Tensor], x0, y0, w, h, ox: int, oy: int):
    """All pixel centres inside the triangles, tested over exactly each triangle's box.

    coef: 9 tensors (N,) of edge coefficients [A0, B0, C0, A1, ...] signed inside-positive;
    x0, y0, w, h: (N,) boxes relative to the pixel (ox, oy). Returns the triangle row (M,),
    relative pixel x, y (M,) and the edge values (M, 3).
    """
    counts = w * h
    dtype = coef[0].dtype
    rows = torch.repeat_interleave(torch.arange(len(counts), device=counts.device), counts)
    # Index within each triangle's box, in float32: exact (boxes hold < 2^24 pixels), and the
    # division below cannot round across an integer for boxes under 4096 pixels wide.
    first = (torch.cumsum(counts, 0) - counts).to(dtype)
    local = torch.arange(len(rows), device=counts.device, dtype=dtype) - first.index_select(0, rows)
    wr = w.to(dtype).index_select(0, rows)
    dy = torch.floor(local / wr)
    cx = (x0.to(dtype) + (ox + 0.5)).index_select(0, rows) + (local - dy * wr)
    cy = (y0.to(dtype) + (oy + 0.5)).index_select(0, rows) + dy
    col = [c.index_select(0, rows) for c in coef]
    e = [torch.addcmul(torch.addcmul(col[3 * k + 2], col[3 * k], cx), col[3 * k + 1], cy) for k in range(3)]
    keep = (torch.minimum(torch.minimum(e[0], e[1]), e[2]) >= 0).nonzero(as_tuple=True)[0]
    px = (cx.index_select(0, keep) - (ox + 0.5)).long()
    py = (cy.index_select(0, keep) - (oy + 0.5)).long()
    return rows.index_select(0, keep), px, py, torch.stack([v.index_select(0, keep) for v in e], dim=1)


def rasterize(
    verts_px: torch.Tensor,
    faces: torch.Tensor,
    height: int,
    width: int,
    cull_backfaces: bool = True,
    near: float = 1e-3,
    with_barycentrics: bool = True,
) -> Fragments:
    """Rasterise one triangle mesh already projected to the screen.

    verts_px: (V, 3) x, y in pixels (x right, y down, pixel centres at i + 0.5) and camera-space
    depth z > 0. faces: (F, 3) vertex indices, counter-clockwise seen from the front in a y-up
    world (clockwise on the y-down screen). Faces with a vertex nearer than ``near`` are dropped
    (our cameras never need clipping). ``with_barycentrics=False`` only finds the covered pixels
    (no depth test; ``face`` is then arbitrary among the covering faces), e.g. for shadows.
    """
    if verts_px.device.type == "cpu":
        return _rasterize_cpu(verts_px, faces, height, width, cull_backfaces, near, with_barycentrics)
    return _rasterize_torch(verts_px, faces, height, width, cull_backfaces, near, with_barycentrics)


def _rasterize_cpu(verts_px, faces, height, width, cull_backfaces, near, with_barycentrics) -> Fragments:
    v = verts_px.detach().to(torch.float32).t().contiguous().numpy()
    f = faces.detach().to(torch.int64).contiguous().numpy()
    zbuf = np.full(height * width, _EMPTY, np.int64)
    _zbuffer(v[0], v[1], v[2], f, height, width, cull_backfaces, np.float32(near), with_barycentrics, zbuf)
    pixel = np.flatnonzero(zbuf != _EMPTY)
    face = zbuf[pixel] & ((1 << _FACE_BITS) - 1)
    out = Fragments(height, width, torch.from_numpy(pixel), torch.from_numpy(face))
    if with_barycentrics:
        bary, depth = _barycentrics(v[0], v[1], v[2], f, pixel, face, width)
        out.bary, out.depth = torch.from_numpy(bary).to(verts_px.dtype), torch.from_numpy(depth).to(verts_px.dtype)
    return out


@numba.njit(cache=True, nogil=True)
def _edges(x, y, z, tri):
    """Edge coefficients (A, B, C) x 3, signed inside-positive, and 1 / (z_k |twice the area|) x 3
    of triangle ``tri`` (3,) -- the torch path's formulas term for term."""
    i0, i1, i2 = tri[0], tri[1], tri[2]
    x0, x1, x2, y0, y1, y2 = x[i0], x[i1], x[i2], y[i0], y[i1], y[i2]
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    s = np.float32(1.0) if area > 0 else np.float32(-1.0)
    inv_area = np.float32(1.0) / abs(area)
    return (
        (y1 - y2) * s,
        (x2 - x1) * s,
        (x1 * y2 - x2 * y1) * s,
        (y2 - y0) * s,
        (x0 - x2) * s,
        (x2 * y0 - x0 * y2) * s,
        (y0 - y1) * s,
        (x1 - x0) * s,
        (x0 * y1 - x1 * y0) * s,
        inv_area / z[i0],
        inv_area / z[i1],
        inv_area / z[i2],
    )


@numba.njit(cache=True, nogil=True)
def _zbuffer(x, y, z, faces, height, width, cull, near, depth_test, zbuf):
    """Fill ``zbuf`` (H * W,) int64: per pixel the least key (quantised depth << _FACE_BITS | face)
    of the faces covering its centre, or (``depth_test`` False) just some covering face."""
    half = np.float32(0.5)
    for f in range(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        if min(z[i0], z[i1], z[i2]) <= near:
            continue
        area = (x[i1] - x[i0]) * (y[i2] - y[i0]) - (x[i2] - x[i0]) * (y[i1] - y[i0])
        if (cull and not area < 0) or area == 0:
            continue
        bx0 = max(np.ceil(min(x[i0], x[i1], x[i2]) - half), np.float32(0))
        by0 = max(np.ceil(min(y[i0], y[i1], y[i2]) - half), np.float32(0))
        bx1 = min(np.floor(max(x[i0], x[i1], x[i2]) - half), np.float32(width - 1))
        by1 = min(np.floor(max(y[i0], y[i1], y[i2]) - half), np.float32(height - 1))
        if bx1 < bx0 or by1 < by0:
            continue
        a0, b0, c0, a1, b1, c1, a2, b2, c2, w0, w1, w2 = _edges(x, y, z, faces[f])
        for py in range(int(by0), int(by1) + 1):
            cy = np.float32(py) + half
            for px in range(int(bx0), int(bx1) + 1):
                cx = np.float32(px) + half
                e0 = c0 + a0 * cx + b0 * cy
                e1 = c1 + a1 * cx + b1 * cy
                e2 = c2 + a2 * cx + b2 * cy
                if e0 >= 0 and e1 >= 0 and e2 >= 0:
                    k = py * width + px
                    if not depth_test:
                        zbuf[k] = f
                        continue
                    depth_q = min(_DEPTH_SCALE / (e0 * w0 + e1 * w1 + e2 * w2), _MAX_DEPTH_Q)
                    key = (np.int64(depth_q) << _FACE_BITS) | f
                    if key < zbuf[k]:
                        zbuf[k] = key


@numba.njit(cache=True, nogil=True)
def _barycentrics(x, y, z, faces, pixel, face, width):
    """Perspective-correct barycentrics (P, 3) and depth (P,) of ``face`` (P,) at ``pixel`` (P,)."""
    bary = np.empty((pixel.shape[0], 3), np.float32)
    depth = np.empty(pixel.shape[0], np.float32)
    for p in range(pixel.shape[0]):
        cx = np.float32(pixel[p] % width) + np.float32(0.5)
        cy = np.float32(pixel[p] // width) + np.float32(0.5)
        a0, b0, c0, a1, b1, c1, a2, b2, c2, w0, w1, w2 = _edges(x, y, z, faces[face[p]])
        # e_k / (z_k |area|): sums to 1 / depth
        q0, q1, q2 = (c0 + a0 * cx + b0 * cy) * w0, (c1 + a1 * cx + b1 * cy) * w1, (c2 + a2 * cx + b2 * cy) * w2
        denom = q0 + q1 + q2
        bary[p, 0], bary[p, 1], bary[p, 2] = q0 / denom, q1 / denom, q2 / denom
        depth[p] = np.float32(1.0) / denom
    return bary, depth


def _rasterize_torch(verts_px, faces, height, width, cull_backfaces, near, with_barycentrics) -> Fragments:
    device = verts_px.device
    empty = torch.zeros(0, dtype=torch.long, device=device)
    # One contiguous (F,) vector per vertex and coordinate: x[k], y[k], z[k] of vertex k.
    cols = verts_px.t().contiguous()
    corners = faces.t()
    x, y, z = ([cols[c].index_select(0, corners[k]) for k in range(3)] for c in range(3))
    # Twice the signed area on the y-down screen: negative for front faces.
    area = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    keep = (torch.minimum(torch.minimum(z[0], z[1]), z[2]) > near) & ((area < 0) if cull_backfaces else (area != 0))
    ids = keep.nonzero(as_tuple=True)[0]
    x, y, z = ([v.index_select(0, ids) for v in vs] for vs in (x, y, z))
    area = area.index_select(0, ids)
    x0 = torch.ceil(torch.minimum(torch.minimum(x[0], x[1]), x[2]) - 0.5).clamp(min=0)
    y0 = torch.ceil(torch.minimum(torch.minimum(y[0], y[1]), y[2]) - 0.5).clamp(min=0)
    x1 = torch.floor(torch.maximum(torch.maximum(x[0], x[1]), x[2]) - 0.5).clamp(max=width - 1)
    y1 = torch.floor(torch.maximum(torch.maximum(y[0], y[1]), y[2]) - 0.5).clamp(max=height - 1)
    w = (x1 - x0 + 1).clamp(min=0).long()
    h = (y1 - y0 + 1).clamp(min=0).long()
    x0, y0 = x0.long(), y0.long()
    # Edge k runs from vertex k+1 to vertex k+2: A x + B y + C is twice the signed area of
    # (pixel, start, end); the sign makes inside positive for either winding. A shared edge gets
    # exactly negated coefficients in its two triangles, so closed meshes have no cracks.
    sign = torch.sign(area)
    coef = []
    for k in range(3):
        a, b = (k + 1) % 3, (k + 2) % 3
        coef += [(y[a] - y[b]) * sign, (x[b] - x[a]) * sign, (x[a] * y[b] - x[b] * y[a]) * sign]
    # sum_k e_k is |twice the area| everywhere: fold it in, so 1/z at a fragment is sum_k e_k wz_k.
    inv_area = 1.0 / area.abs()
    wz = torch.stack([inv_area / z[k] for k in range(3)], dim=1)

    drawn = (w > 0) & (h > 0)
    if not bool(drawn.any()):
        none = Fragments(height, width, empty, empty)
        if with_barycentrics:
            none.bary, none.depth = torch.zeros(0, 3, device=device), torch.zeros(0, device=device)
        return none
    # Buffers only over the drawn triangles' bounding box, in its own row-major order.
    bx0, by0 = int(x0[drawn].min()), int(y0[drawn].min())
    rw = int((x0 + w)[drawn].max()) - bx0
    rh = int((y0 + h)[drawn].max()) - by0
    x0, y0 = x0 - bx0, y0 - by0
    covered = torch.zeros(rh * rw, dtype=torch.bool, device=device)
    zbuf = torch.full((rh * rw,), _EMPTY, dtype=torch.int64, device=device)
    # Chunks of whole triangles with at most _MAX_CANDIDATES box pixels (a bigger triangle alone).
    ends = torch.cumsum(w * h, 0)
    total = int(ends[-1])
    cuts = torch.searchsorted(
        ends, torch.arange(_MAX_CANDIDATES, max(total, _MAX_CANDIDATES), _MAX_CANDIDATES, device=device)
    )
    bounds = torch.unique(
        torch.cat([torch.zeros(1, dtype=torch.long, device=device), cuts + 1, torch.tensor([len(ends)], device=device)])
    )
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        if b <= a:
            continue
        rows, px, py, e = _box_fragments([c[a:b] for c in coef], x0[a:b], y0[a:b], w[a:b], h[a:b], bx0, by0)
        rows = rows + a
        if not with_barycentrics:
            covered[py * rw + px] = True
            continue
        frag_inv_z = (e * wz.index_select(0, rows)).sum(dim=1)
        depth_q = (float(_DEPTH_SCALE) / frag_inv_z).clamp(max=float(_MAX_DEPTH_Q)).long()
        zbuf.scatter_reduce_(0, py * rw + px, (depth_q << _FACE_BITS) | rows, reduce="amin")
    local = (covered if not with_barycentrics else zbuf != _EMPTY).nonzero(as_tuple=True)[0]
    ly, lx = torch.div(local, rw, rounding_mode="floor"), local % rw
    pixel = (ly + by0) * width + (lx + bx0)
    if not with_barycentrics:
        return Fragments(height, width, pixel, torch.zeros_like(pixel))
    rows = zbuf[local] & ((1 << _FACE_BITS) - 1)

    # Perspective-correct barycentrics of the winning face at each covered pixel centre.
    cx = (lx + bx0).to(verts_px.dtype) + 0.5
    cy = (ly + by0).to(verts_px.dtype) + 0.5
    c = [v.index_select(0, rows) for v in coef]
    e = torch.stack(
        [torch.addcmul(torch.addcmul(c[3 * k + 2], c[3 * k], cx), c[3 * k + 1], cy) for k in range(3)], dim=1
    )
    bp = e * wz.index_select(0, rows)  # e_k / (z_k |area|): sums to 1 / depth
    denom = bp.sum(dim=1, keepdim=True)
    return Fragments(height, width, pixel, ids.index_select(0, rows), bp / denom, 1.0 / denom[:, 0])


def interpolate(frags: Fragments, faces: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """Per-vertex ``values`` (V, C) at the fragments of ``faces`` (F, 3): (P, C), weighted by the
    fragments' barycentrics."""
    if values.device.type == "cpu":
        v = values.detach().to(torch.float32).contiguous().numpy()
        return torch.from_numpy(
            _interpolate(frags.face.numpy(), frags.bary.numpy(), faces.to(torch.int64).numpy(), v)
        ).to(values.dtype)
    corners = values.index_select(0, faces.index_select(0, frags.face).reshape(-1)).view(-1, 3, values.shape[1])
    return (corners * frags.bary[..., None]).sum(dim=1)


@numba.njit(cache=True, nogil=True)
def _interpolate(face, bary, faces, values):
    out = np.empty((face.shape[0], values.shape[1]), np.float32)
    for p in range(face.shape[0]):
        i0, i1, i2 = faces[face[p], 0], faces[face[p], 1], faces[face[p], 2]
        for c in range(values.shape[1]):
            out[p, c] = values[i0, c] * bary[p, 0] + values[i1, c] * bary[p, 1] + values[i2, c] * bary[p, 2]
    return out


def coverage(verts_px: torch.Tensor, faces: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(H, W) bool: pixels covered by any face of either orientation (for projected shadows)."""
    return rasterize(verts_px, faces, height, width, cull_backfaces=False, with_barycentrics=False).mask
