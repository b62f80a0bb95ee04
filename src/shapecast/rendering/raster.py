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
    cuts = torch.searchsorted(ends, torch.arange(_MAX_CANDIDATES, max(total, _MAX_CANDIDATES), _MAX_CANDIDATES, device=device))
    bounds = torch.unique(torch.cat([torch.zeros(1, dtype=torch.long, device=device), cuts + 1, torch.tensor([len(ends)], device=device)]))
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        if b <= a:
            continue
        rows, px, py, e = _box_fragments([c[a:b] for c in coef], x0[a:b], y0[a:b], w[a:b], h[a:b], bx0, by0)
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
    cx = (lx + bx0).to(verts_px.dtype) + 0.5
    cy = (ly + by0).to(verts_px.dtype) + 0.5
    c = [v.index_select(0, rows) for v in coef]
    e = torch.stack([torch.addcmul(torch.addcmul(c[3 * k + 2], c[3 * k], cx), c[3 * k + 1], cy) for k in range(3)], dim=1)
    bp = e * wz.index_select(0, rows)  # e_k / (z_k |area|): sums to 1 / depth
    denom = bp.sum(dim=1, keepdim=True)
    return Fragments(height, width, pixel, ids.index_select(0, rows), bp / denom, 1.0 / denom[:, 0])


def coverage(verts_px: torch.Tensor, faces: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(H, W) bool: pixels covered by any face of either orientation (for projected shadows)."""
    return rasterize(verts_px, faces, height, width, cull_backfaces=False, with_barycentrics=False).mask
