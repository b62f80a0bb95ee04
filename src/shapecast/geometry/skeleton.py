"""Kinematic skeletons and batched forward kinematics.

Convention everywhere in shapecast: rotation matrices act on column vectors, and a joint's global
rotation is its parent's global rotation times its local one:

    R_global[i] = R_global[parent[i]] @ R_local[i]
    p[i]        = p[parent[i]] + R_global[parent[i]] @ offset[i]
    p[root]     = root_position + offset[root]

(SMPL's own convention; the root rotates about its own rest position.) Formats written in the
row-vector convention (the Human3.6M and CMU exponential-map text files) are converted by their
readers with ``rowvec_local_rotmats``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import torch

from shapecast.geometry.rotations import rotvec_to_rotmat


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A kinematic tree: joint names, parents (parent index < child index, root -1) and rest offsets.

    ``offsets_m`` (J, 3) is each joint's rest position relative to its parent, in metres; a
    root's entry is its rest position in the world. Joint 0 is a root; a joint subset
    (``subset``) may have further roots (a forest). Shape-dependent skeletons (SMPL) build one
    Skeleton per body shape, see ``shapecast.body.smpl``.
    """

    name: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets_m: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        j = len(self.joint_names)
        if len(self.parents) != j or self.offsets_m.shape != (j, 3):
            raise ValueError(
                f"skeleton {self.name}: {j} names, {len(self.parents)} parents, offsets {self.offsets_m.shape}"
            )
        for i, p in enumerate(self.parents):
            if p >= i or p < -1:
                raise ValueError(f"skeleton {self.name}: joint {i} has parent {p}; parents must precede children")

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"skeleton {self.name} has no joint {name!r}") from None

    def children(self, i: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == i]

    def subset(self, joints: tuple[int, ...] | list[int], name: str) -> Skeleton:
        """The skeleton of ``joints`` alone (increasing indices, in that order): each joint's parent
        is its nearest kept ancestor (-1 where none is kept), its offset its rest position relative
        to that ancestor (to the origin for a root), so the rest pose is unchanged. A dropped
        ancestor that is a kept joint's twin (same parent, same offset: the same point in every
        pose) stands for that joint. For drawing joint-position data."""
        keep = [int(j) for j in joints]
        if sorted(set(keep)) != keep or not keep or keep[0] < 0 or keep[-1] >= self.num_joints:
            raise ValueError(f"skeleton {self.name}: joints of a subset must increase within 0..{self.num_joints - 1}")
        index = {j: k for k, j in enumerate(keep)}
        twin = {
            d: q
            for d in range(self.num_joints)
            if d not in index
            for q in reversed(keep)
            if q < d and self.parents[q] == self.parents[d] and np.allclose(self.offsets_m[q], self.offsets_m[d])
        }
        rest = self.rest_positions_m()
        parents, offsets = [], []
        for j in keep:
            p = self.parents[j]
            while p >= 0 and p not in index:
                p = twin.get(p, self.parents[p])
            parents.append(index[p] if p >= 0 else -1)
            offsets.append(rest[j] - (rest[p] if p >= 0 else 0.0))
        meta = {"source_skeleton": self.name, "source_joints": tuple(keep)}
        return Skeleton(
            name, tuple(self.joint_names[j] for j in keep), tuple(parents), np.asarray(offsets, np.float64), meta
        )

    def rest_positions_m(self) -> np.ndarray:
        """(J, 3) joint positions at zero rotation."""
        pos = np.zeros_like(self.offsets_m)
        for i, p in enumerate(self.parents):
            pos[i] = self.offsets_m[i] + (pos[p] if p >= 0 else 0.0)
        return pos

    def forward(
        self,
        local_rotmats: torch.Tensor,
        root_position_m: torch.Tensor | None = None,
        offsets_m: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """FK with this skeleton's offsets (or per-batch ``offsets_m`` (..., J, 3)); see ``forward_kinematics``."""
        if offsets_m is None:
            offsets_m = torch.as_tensor(self.offsets_m, dtype=local_rotmats.dtype, device=local_rotmats.device)
        return forward_kinematics(local_rotmats, offsets_m, self.parents, root_position_m)


def forward_kinematics(
    local_rotmats: torch.Tensor,
    offsets: torch.Tensor,
    parents: tuple[int, ...] | list[int],
    root_position: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Local joint rotations -> global rotations and joint positions.

    local_rotmats: (..., J, 3, 3); offsets: (J, 3) or broadcastable (..., J, 3) rest offsets;
    root_position: (..., 3) or None. Returns global_rotmats (..., J, 3, 3), positions (..., J, 3),
    in the unit of ``offsets``. All joints at one depth of the tree are composed at once (SMPL:
    10 depths for 24 joints), so a fit's forward and backward passes take fewer than half the steps.
    """
    j = local_rotmats.shape[-3]
    batch = local_rotmats.shape[:-3]
    offsets = offsets.to(local_rotmats.dtype).expand(*batch, j, 3)
    depths, order = _depth_levels(tuple(int(p) for p in parents), local_rotmats.device)
    roots = depths[0][0]
    rots = local_rotmats.index_select(-3, roots)
    pos = offsets.index_select(-2, roots)
    if root_position is not None:
        pos = pos + root_position.to(pos.dtype)[..., None, :]
    all_rots, all_pos = [rots], [pos]
    for joints, parent_slot in depths[1:]:
        parent_rots = rots.index_select(-3, parent_slot)
        pos = pos.index_select(-2, parent_slot) + (parent_rots @ offsets.index_select(-2, joints)[..., None])[..., 0]
        rots = parent_rots @ local_rotmats.index_select(-3, joints)
        all_rots.append(rots)
        all_pos.append(pos)
    return torch.cat(all_rots, dim=-3).index_select(-3, order), torch.cat(all_pos, dim=-2).index_select(-2, order)


@lru_cache(maxsize=64)
def _depth_levels(
    parents: tuple[int, ...], device: torch.device
) -> tuple[list[tuple[torch.Tensor, torch.Tensor]], torch.Tensor]:
    """Joints grouped by depth in the tree: per depth (joints (n,), each one's parent's slot in the
    previous depth (n,)); and the permutation (J,) from depth order back to joint order."""
    depth = []
    for p in parents:
        depth.append(0 if p < 0 else depth[p] + 1)
    levels, slot = [], {}
    for d in range(max(depth) + 1):
        joints = [i for i in range(len(parents)) if depth[i] == d]
        levels.append(
            (
                torch.tensor(joints, device=device),
                torch.tensor([slot[parents[i]] for i in joints] if d else [], dtype=torch.long, device=device),
            )
        )
        slot.update({i: k for k, i in enumerate(joints)})
    flat = [i for joints, _ in levels for i in joints.tolist()]
    order = torch.empty(len(flat), dtype=torch.long, device=device)
    order[torch.tensor(flat, device=device)] = torch.arange(len(flat), device=device)
    return levels, order


def rowvec_local_rotmats(expmap: torch.Tensor) -> torch.Tensor:
    """(..., 3) exponential maps of a row-vector format (p = offset @ R_parent) -> column-convention
    local rotation matrices (..., 3, 3): the transpose of Rodrigues' matrix."""
    return rotvec_to_rotmat(expmap).transpose(-1, -2)
