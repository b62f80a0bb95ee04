"""A vectorised z-buffer triangle rasteriser in torch: no display, no GPU, no OpenGL needed.

Each triangle becomes three edge functions ``e_k(x, y) = A_k x + B_k y + C_k`` (the edge opposite
vertex k), signed so that inside means all three >= 0; ``e_k / sum(e)`` are the screen-space
barycentric weights. Triangles are binned by the size of their pixel bounding box and each bin
tests all pixel centres of its boxes at once, so the work is the covered area plus a little per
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
_BIN_SIDES = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024, 1536, 2048, 4096)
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


def _edge_table(p0: torch.Tensor, p1: torch.Tensor, p2: torch.Tensor) -> torch.Tensor:
    """Screen positions (N, 2) of the three vertices -> edge coefficients (N, 3, 3): [A, B, C] of
    edge k, which runs from vertex k+1 to vertex k+2; A x + B y + C is twice the signed area of
    (pixel, start, end)."""
    rows = []
    for a, b in ((p1, p2), (p2, p0), (p0, p1)):
        rows.append(torch.stack([a[:, 1] - b[:, 1], b[:, 0] - a[:, 0], a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]], dim=-1))
    return torch.stack(rows, dim=1)


def _bin_fragments(coef, x0, y0, w, h, side):
    """All pixel centres inside the triangles of one bin (boxes at most side x side).

    coef: (N, 3, 3) edge coefficients signed inside-positive. Returns the triangle row (M,),
    flat pixel index inside the bin's boxes as (row, dy, dx) and the edge values (M, 3).
    """
    d = torch.arange(side, device=coef.device)
    cx = (x0[:, None] + d).to(coef.dtype) + 0.5  # (N, S)
    cy = (y0[:, None] + d).to(coef.dtype) + 0.5
    # e_k[n, j, i] = A_k cx[i] + (B_k cy[j] + C_k): one full-size add per edge.
    edges = [
        (coef[:, k, 0, None] * cx)[:, None, :] + torch.addcmul(coef[:, k, 2, None], coef[:, k, 1, None], cy)[:, :, None]
        for k in range(3)
    ]
    inside = torch.minimum(torch.minimum(edges[0], edges[1]), edges[2]) >= 0
    inside &= (d[None, :, None] < h[:, None, None]) & (d[None, None, :] < w[:, None, None])
    flat = inside.view(-1).nonzero(as_tuple=True)[0]
    rows = flat // (side * side)
    rem = flat - rows * (side * side)
    dy = rem // side
    e = torch.stack([edge.view(-1).index_select(0, flat) for edge in edges], dim=1)
    return rows, x0.index_select(0, rows) + (rem - dy * side), y0.index_select(0, rows) + dy, e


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
    p0, p1, p2 = (verts_px.index_select(0, faces[:, k]) for k in range(3))
    # Twice the signed area on the y-down screen: negative for front faces.
    area = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p2[:, 0] - p0[:, 0]) * (p1[:, 1] - p0[:, 1])
    lo = torch.minimum(torch.minimum(p0, p1), p2)
    hi = torch.maximum(torch.maximum(p0, p1), p2)
    x0 = torch.ceil(lo[:, 0] - 0.5).clamp(min=0)
    y0 = torch.ceil(lo[:, 1] - 0.5).clamp(min=0)
    w = torch.floor(hi[:, 0] - 0.5).clamp(max=width - 1) - x0 + 1
    h = torch.floor(hi[:, 1] - 0.5).clamp(max=height - 1) - y0 + 1
    keep = (lo[:, 2] > near) & ((area < 0) if cull_backfaces else (area != 0)) & (w > 0) & (h > 0)
    ids = keep.nonzero(as_tuple=True)[0]
    p0, p1, p2 = p0[ids], p1[ids], p2[ids]
    # Inside-positive for either winding.
    coef = _edge_table(p0[:, :2], p1[:, :2], p2[:, :2]) * torch.sign(area[ids])[:, None, None]
    x0, y0, w, h = x0[ids].long(), y0[ids].long(), w[ids].long(), h[ids].long()
    inv_z = 1.0 / torch.stack([p0[:, 2], p1[:, 2], p2[:, 2]], dim=1)
    # sum_k e_k is twice the area everywhere: fold it in, so 1/z at a fragment is sum_k e_k wz_k.
    wz = inv_z / (coef[:, :, 0] * p0[:, None, 0] + coef[:, :, 1] * p0[:, None, 1] + coef[:, :, 2]).sum(1, keepdim=True)

    sides = torch.tensor(_BIN_SIDES, device=device)
    bins = torch.bucketize(torch.maximum(w, h), sides)
    covered = torch.zeros(height * width, dtype=torch.bool, device=device)
    zbuf = torch.full((height * width,), _EMPTY, dtype=torch.int64, device=device)
    for b in torch.unique(bins).tolist():
        side = _BIN_SIDES[b]
        members = (bins == b).nonzero(as_tuple=True)[0]
        step = max(1, _MAX_CANDIDATES // (side * side))
        for start in range(0, members.numel(), step):
            m = members[start : start + step]
            rows, px, py, e = _bin_fragments(coef[m], x0[m], y0[m], w[m], h[m], side)
            if not with_barycentrics:
                covered[py * width + px] = True
                continue
            tri_rows = m.index_select(0, rows)
            frag_inv_z = (e * wz.index_select(0, tri_rows)).sum(dim=1)
            depth_q = (_DEPTH_SCALE / frag_inv_z).clamp(max=2.0**38 - 1).long()
            zbuf.scatter_reduce_(0, py * width + px, (depth_q << _FACE_BITS) | tri_rows, reduce="amin")
    if not with_barycentrics:
        pixel = covered.nonzero(as_tuple=True)[0]
        return Fragments(height, width, pixel, torch.zeros_like(pixel))
    pixel = (zbuf != _EMPTY).nonzero(as_tuple=True)[0]
    rows = zbuf[pixel] & ((1 << _FACE_BITS) - 1)

    # Perspective-correct barycentrics of the winning face at each covered pixel centre.
    c = coef[rows]  # (P, 3, 3)
    cx = (pixel % width).to(c.dtype) + 0.5
    cy = (pixel // width).to(c.dtype) + 0.5
    e = c[..., 0] * cx[:, None] + c[..., 1] * cy[:, None] + c[..., 2]
    bp = e * inv_z[rows]
    denom = bp.sum(dim=1, keepdim=True)
    return Fragments(height, width, pixel, ids[rows], bp / denom, (e.sum(dim=1, keepdim=True) / denom)[:, 0])


def coverage(verts_px: torch.Tensor, faces: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(H, W) bool: pixels covered by any face of either orientation (for projected shadows)."""
    return rasterize(verts_px, faces, height, width, cull_backfaces=False, with_barycentrics=False).mask
