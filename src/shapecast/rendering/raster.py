"""A vectorised z-buffer triangle rasteriser in torch: no display, no GPU, no OpenGL needed.

Each triangle becomes three edge functions ``e_k(x, y) = A_k x + B_k y + C_k`` (the edge opposite
vertex k), signed so that inside means all three >= 0; ``e_k / sum(e)`` are the screen-space
barycentric weights. Every pixel centre of every triangle's bounding box is tested at once (the
boxes are enumerated with ``repeat_interleave``), so the work is the boxes' area plus a little per
triangle. The nearest fragment per pixel wins through one ``scatter_reduce`` of int64 keys packing
(depth, face), which also makes the result deterministic (equal depths go to the lower face).
Neighbouring triangles evaluate a shared edge with exactly negated coefficients, so meshes render
without cracks.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

_FACE_BITS = 24  # up to 16.7 M faces per draw
_DEPTH_SCALE = 2.0**38 / 1000.0  # depth quantum ~4 nm over 0..1000 m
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


def _edge_table(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Vertex x, y (N, 3) on the screen -> edge coefficients (N, 3, 3): [A, B, C] of edge k, which
    runs from vertex k+1 to vertex k+2; A x + B y + C is twice the signed area of (pixel, start, end)."""
    x1, x2 = x.roll(-1, dims=1), x.roll(-2, dims=1)
    y1, y2 = y.roll(-1, dims=1), y.roll(-2, dims=1)
    return torch.stack([y1 - y2, x2 - x1, x1 * y2 - x2 * y1], dim=-1)


def _box_fragments(coef: torch.Tensor, x0, y0, w, h, ox: int, oy: int):
    """All pixel centres inside the triangles, tested over exactly each triangle's box.

    coef: (N, 9) edge coefficients [A0, B0, C0, A1, ...] signed inside-positive; x0, y0, w, h:
    (N,) boxes relative to the pixel (ox, oy). Returns the triangle row (M,), relative pixel x, y (M,)
    and edge values (M, 3).
    """
    counts = w * h
    rows = torch.repeat_interleave(torch.arange(len(counts), device=coef.device), counts)
    first = torch.cumsum(counts, 0) - counts
    local = torch.arange(len(rows), device=coef.device) - first.index_select(0, rows)
    wr = w.index_select(0, rows)
    dy = torch.div(local, wr, rounding_mode="floor")
    px = x0.index_select(0, rows) + (local - dy * wr)
    py = y0.index_select(0, rows) + dy
    c = coef.index_select(0, rows)
    cx = (px + ox).to(c.dtype) + 0.5
    cy = (py + oy).to(c.dtype) + 0.5
    e = torch.stack([torch.addcmul(torch.addcmul(c[:, 3 * k + 2], c[:, 3 * k], cx), c[:, 3 * k + 1], cy) for k in range(3)], 1)
    keep = (e.amin(dim=1) >= 0).nonzero(as_tuple=True)[0]
    return rows.index_select(0, keep), px.index_select(0, keep), py.index_select(0, keep), e.index_select(0, keep)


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
    device = verts_px.device
    tri = verts_px.index_select(0, faces.reshape(-1)).view(-1, 3, 3)  # (F, 3 vertices, xyz)
    x, y = tri[:, :, 0], tri[:, :, 1]
    # Twice the signed area on the y-down screen: negative for front faces.
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    keep = (tri[:, :, 2].amin(dim=1) > near) & ((area < 0) if cull_backfaces else (area != 0))
    ids = keep.nonzero(as_tuple=True)[0]
    tri = tri.index_select(0, ids)
    area = area.index_select(0, ids)
    lo = tri[:, :, :2].amin(dim=1)
    hi = tri[:, :, :2].amax(dim=1)
    x0 = torch.ceil(lo[:, 0] - 0.5).clamp(min=0)
    y0 = torch.ceil(lo[:, 1] - 0.5).clamp(min=0)
    w = (torch.floor(hi[:, 0] - 0.5).clamp(max=width - 1) - x0 + 1).clamp(min=0).long()
    h = (torch.floor(hi[:, 1] - 0.5).clamp(max=height - 1) - y0 + 1).clamp(min=0).long()
    x0, y0 = x0.long(), y0.long()
    coef = _edge_table(tri[:, :, 0], tri[:, :, 1]) * torch.sign(area)[:, None, None]  # inside-positive
    # sum_k e_k is twice the area everywhere: fold it in, so 1/z at a fragment is sum_k e_k wz_k.
    wz = 1.0 / (tri[:, :, 2] * area.abs()[:, None])

    coef = coef.reshape(-1, 9)
    empty = torch.zeros(0, dtype=torch.long, device=device)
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
    total = int(ends[-1]) if len(ends) else 0
    cuts = torch.searchsorted(ends, torch.arange(_MAX_CANDIDATES, max(total, _MAX_CANDIDATES), _MAX_CANDIDATES, device=device))
    bounds = torch.unique(torch.cat([torch.zeros(1, dtype=torch.long, device=device), cuts + 1, torch.tensor([len(ends)], device=device)]))
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        if b <= a:
            continue
        rows, px, py, e = _box_fragments(coef[a:b], x0[a:b], y0[a:b], w[a:b], h[a:b], bx0, by0)
        rows = rows + a
        if not with_barycentrics:
            covered[py * rw + px] = True
            continue
        frag_inv_z = (e * wz.index_select(0, rows)).sum(dim=1)
        depth_q = (_DEPTH_SCALE / frag_inv_z).clamp(max=2.0**38 - 1).long()
        zbuf.scatter_reduce_(0, py * rw + px, (depth_q << _FACE_BITS) | rows, reduce="amin")
    local = (covered if not with_barycentrics else zbuf != _EMPTY).nonzero(as_tuple=True)[0]
    ly, lx = torch.div(local, rw, rounding_mode="floor"), local % rw
    pixel = (ly + by0) * width + (lx + bx0)
    if not with_barycentrics:
        return Fragments(height, width, pixel, torch.zeros_like(pixel))
    rows = zbuf[local] & ((1 << _FACE_BITS) - 1)

    # Perspective-correct barycentrics of the winning face at each covered pixel centre.
    c = coef.index_select(0, rows).view(-1, 3, 3)
    cx = (lx + bx0).to(c.dtype) + 0.5
    cy = (ly + by0).to(c.dtype) + 0.5
    e = c[..., 0] * cx[:, None] + c[..., 1] * cy[:, None] + c[..., 2]
    bp = e * wz.index_select(0, rows)  # e_k / (z_k |area|): sums to 1 / depth
    denom = bp.sum(dim=1, keepdim=True)
    return Fragments(height, width, pixel, ids.index_select(0, rows), bp / denom, 1.0 / denom[:, 0])


def coverage(verts_px: torch.Tensor, faces: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(H, W) bool: pixels covered by any face of either orientation (for projected shadows)."""
    return rasterize(verts_px, faces, height, width, cull_backfaces=False, with_barycentrics=False).mask
