"""What the flat per-frame feature vectors of the store mean.

- ``smpl72``: 24 SMPL joints x axis-angle (radians), root orientation first; translation is not a
  feature (the store keeps it as ``trans`` (T, 3) metres beside the features).
- ``h36m99``: the Human3.6M text files' 99 values: [0:3] root translation (mm), [3:6] root
  orientation, then joints 1..31 as exponential maps of the row-vector convention.
- ``cmu117``: the CMU (Li et al. 2018) text files' 117 values: [0:3] root position (ASF units,
  0.05644 m), [3:6] root orientation, then joints 1..37 likewise.

For h36m99 and cmu117 the rotations of joints 0..J-1 are the columns 3 : 3+3J, joint-major.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from shapecast.body.skeletons import CMU_UNIT_M, H36M_UNIT_M, cmu_skeleton, h36m_skeleton
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton, rowvec_local_rotmats

__all__ = ["Representation", "REPRESENTATIONS", "get_representation"]


@dataclass(frozen=True)
class Representation:
    """Metadata of one feature layout.

    name: store name; dim: D; skeleton_name: store skeleton name; num_joints: J;
    translation_dims: columns holding the root position (empty for smpl72);
    root_orientation_dims: columns of the root orientation (zeroed by the thesis loss and the
    Euler protocol); rotation_start: first rotation column; rowvec: the file's convention;
    translation_unit_m: metres per unit of the translation columns.
    """

    name: str
    dim: int
    skeleton_name: str
    num_joints: int
    translation_dims: tuple[int, ...]
    root_orientation_dims: tuple[int, ...]
    rotation_start: int
    rowvec: bool
    translation_unit_m: float = 1.0

    @property
    def rotation_dims(self) -> tuple[int, ...]:
        """All columns that are exponential maps (root orientation included)."""
        return tuple(range(self.rotation_start, self.rotation_start + 3 * self.num_joints))

    def check(self, features: torch.Tensor) -> None:
        if features.shape[-1] != self.dim:
            raise ValueError(f"{self.name} features have {self.dim} values per frame, got {features.shape[-1]}")

    def features_to_rotvecs(self, features: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., J, 3) exponential maps as stored (root first)."""
        self.check(features)
        rot = features[..., self.rotation_start : self.rotation_start + 3 * self.num_joints]
        return rot.reshape(*features.shape[:-1], self.num_joints, 3)

    def features_to_local_rotmats(self, features: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., J, 3, 3) local rotations in shapecast's column-vector convention."""
        rotvecs = self.features_to_rotvecs(torch.as_tensor(features))
        return rowvec_local_rotmats(rotvecs) if self.rowvec else rotvec_to_rotmat(rotvecs)

    def root_position_m(self, features: torch.Tensor, trans: torch.Tensor | None = None) -> torch.Tensor:
        """(..., D) -> (..., 3) root position in metres (for smpl72: ``trans`` or zeros)."""
        features = torch.as_tensor(features)
        self.check(features)
        if not self.translation_dims:
            if trans is not None:
                return torch.as_tensor(trans, dtype=features.dtype, device=features.device)
            return features.new_zeros(*features.shape[:-1], 3)
        return features[..., list(self.translation_dims)] * self.translation_unit_m

    def zero_root(self, features: torch.Tensor, translation: bool = False) -> torch.Tensor:
        """Copy with the root orientation (and optionally the translation) set to zero."""
        out = features.clone()
        dims = list(self.root_orientation_dims) + (list(self.translation_dims) if translation else [])
        out[..., dims] = 0
        return out

    def skeleton(self, betas=None) -> Skeleton:
        """The fixed skeleton (h36m/cmu) or the SMPL-24 skeleton of ``betas``."""
        if self.skeleton_name == "smpl24":
            from shapecast.body.smpl import smpl_skeleton

            return smpl_skeleton(betas)
        return h36m_skeleton() if self.skeleton_name == "h36m32" else cmu_skeleton()

    def joints_m(self, features: torch.Tensor, trans: torch.Tensor | None = None, betas=None) -> torch.Tensor:
        """FK: (..., D) features -> (..., J, 3) joint positions in metres."""
        features = torch.as_tensor(features)
        if self.skeleton_name == "smpl24":
            from shapecast.body.smpl import smpl_joints_m

            poses = self.features_to_rotvecs(features)
            flat = poses.reshape(-1, 1, 24, 3) if poses.ndim == 2 else poses
            out = smpl_joints_m(flat, betas, trans)
            return out.reshape(*features.shape[:-1], 24, 3)
        rotmats = self.features_to_local_rotmats(features)
        _, pos = self.skeleton().forward(rotmats, self.root_position_m(features))
        return pos


REPRESENTATIONS: dict[str, Representation] = {
    "smpl72": Representation("smpl72", 72, "smpl24", 24, (), (0, 1, 2), 0, False),
    "h36m99": Representation("h36m99", 99, "h36m32", 32, (0, 1, 2), (3, 4, 5), 3, True, H36M_UNIT_M),
    "cmu117": Representation("cmu117", 117, "cmu38", 38, (0, 1, 2), (3, 4, 5), 3, True, CMU_UNIT_M),
}


def get_representation(name: str) -> Representation:
    try:
        return REPRESENTATIONS[name]
    except KeyError:
        raise KeyError(f"unknown representation {name!r}; known: {', '.join(REPRESENTATIONS)}") from None
