"""What the flat per-frame feature vectors of the store mean.

- ``smpl72``: 24 SMPL joints x axis-angle (radians), root orientation first; translation is not a
  feature (the store keeps it as ``trans`` (T, 3) metres beside the features).
- ``h36m99``: the Human3.6M text files' 99 values: [0:3] root translation (mm), [3:6] root
  orientation, then joints 1..31 as exponential maps of the row-vector convention.
- ``cmu117``: the CMU (Li et al. 2018) text files' 117 values: [0:3] root position (ASF units,
  0.05644 m), [3:6] root orientation, then joints 1..37 likewise.

For h36m99 and cmu117 the rotations of joints 0..J-1 are the columns 3 : 3+3J, joint-major.

Joint positions, as the 3D-joint papers (Mao et al. 2019 and later) forecast them: per frame the
positions by this package's FK of an exponential-map file with the global rotation and
translation zeroed, of the joints those papers keep, x y z per joint, millimetres. They have no
rotation, root or translation columns.

- ``h36m_joints66``: from h36m99, the 22 joints of H3.6M-32 that move once the root is zeroed
  (``H36M_MAO_PREDICTED``: the others are fixed or sit on another joint); skeleton ``h36m22``.
- ``cmu_joints75``: from cmu117, the 25 joints of Mao et al.'s CMU code (``CMU_MAO_PREDICTED``);
  skeleton ``cmu25``.

The stochastic protocol (DLow and later; ``shapecast.evaluation.diversity``) reads positions
differently: relative to the root but with the global rotation kept (``keeps_orientation``: only
the translation is zeroed), of the 16 joints it scores, millimetres as the others:

- ``h36m_joints48``: from h36m99, ``H36M_DLOW_JOINTS``; skeleton ``h36m16``.
- ``cmu_joints48``: from cmu117, ``CMU_DLOW_JOINTS`` (the same body points); skeleton ``cmu16``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import torch

from shapecast.body.skeletons import (
    CMU_DLOW_JOINTS,
    CMU_MAO_PREDICTED,
    CMU_UNIT_M,
    H36M_DLOW_JOINTS,
    H36M_MAO_PREDICTED,
    H36M_UNIT_M,
    skeleton_by_name,
)
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton, rowvec_local_rotmats

__all__ = ["Representation", "REPRESENTATIONS", "JOINT_REPRESENTATIONS", "get_representation"]


@dataclass(frozen=True)
class Representation:
    """Metadata of one feature layout.

    name: store name; dim: D; skeleton_name: store skeleton name; num_joints: J;
    translation_dims: columns holding the root position (empty for smpl72);
    root_orientation_dims: columns of the root orientation (zeroed by the thesis loss and the
    Euler protocol); rotation_start: first rotation column; rowvec: the file's convention;
    translation_unit_m: metres per unit of the translation columns.

    Joint-position layouts: source: the rotation representation they are computed from;
    source_joints: the source skeleton's joints kept, in column order (J = num_joints of them);
    position_unit_m: metres per unit of the position columns; keeps_orientation: the positions
    keep the global rotation (only the root translation is zeroed). Their ``rotation_dims`` is empty.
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
    source: str = ""
    source_joints: tuple[int, ...] = ()
    position_unit_m: float = 1.0
    keeps_orientation: bool = False

    @property
    def is_positions(self) -> bool:
        """The features are joint positions (no rotations)."""
        return bool(self.source)

    @property
    def rotation_dims(self) -> tuple[int, ...]:
        """All columns that are exponential maps (root orientation included); empty for positions."""
        if self.is_positions:
            return ()
        return tuple(range(self.rotation_start, self.rotation_start + 3 * self.num_joints))

    def check(self, features: torch.Tensor) -> None:
        if features.shape[-1] != self.dim:
            raise ValueError(f"{self.name} features have {self.dim} values per frame, got {features.shape[-1]}")

    def _check_rotations(self) -> None:
        if self.is_positions:
            raise ValueError(f"{self.name} holds joint positions, not rotations")

    def features_to_rotvecs(self, features: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., J, 3) exponential maps as stored (root first)."""
        self._check_rotations()
        self.check(features)
        rot = features[..., self.rotation_start : self.rotation_start + 3 * self.num_joints]
        return rot.reshape(*features.shape[:-1], self.num_joints, 3)

    def features_to_local_rotmats(self, features: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., J, 3, 3) local rotations in shapecast's column-vector convention."""
        self._check_rotations()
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
        """The fixed skeleton (h36m/cmu, or the joint subset of a position layout) or the SMPL-24
        skeleton of ``betas``."""
        if self.skeleton_name == "smpl24":
            from shapecast.body.smpl import smpl_skeleton

            return smpl_skeleton(betas)
        return skeleton_by_name(self.skeleton_name)

    def joints_m(self, features: torch.Tensor, trans: torch.Tensor | None = None, betas=None) -> torch.Tensor:
        """FK: (..., D) features -> (..., J, 3) joint positions in metres (positions: as stored)."""
        features = torch.as_tensor(features)
        if self.is_positions:
            self.check(features)
            return features.reshape(*features.shape[:-1], self.num_joints, 3) * self.position_unit_m
        if self.skeleton_name == "smpl24":
            from shapecast.body.smpl import smpl_joints_m

            poses = self.features_to_rotvecs(features)
            flat = poses.reshape(-1, 1, 24, 3) if poses.ndim == 2 else poses
            out = smpl_joints_m(flat, betas, trans)
            return out.reshape(*features.shape[:-1], 24, 3)
        rotmats = self.features_to_local_rotmats(features)
        _, pos = self.skeleton().forward(rotmats, self.root_position_m(features))
        return pos

    def full_joints_m(self, features: torch.Tensor) -> torch.Tensor:
        """Position layouts: (..., D) -> (..., J_source, 3) metres, every joint of the source
        skeleton as the 3D protocols fill them in: the kept joints as stored, each dropped joint
        that is the same point as a kept one (zero offset from it, or a twin sibling) copied from
        it, the others at their rest position (with the root zeroed they do not move: the root,
        its zero-offset children, joints below rotation-free hip joints). With ``keeps_orientation``
        those move: each sits on its nearest kept ancestor (the root, at the origin, where none),
        which draws end effectors folded onto their joint. Other layouts: ``joints_m``
        with the root zeroed."""
        features = torch.as_tensor(features)
        if not self.is_positions:
            return self.joints_m(self.zero_root(features, translation=True))
        kept = self.joints_m(features)
        rest, source_of = _source_fill(self.name)
        out = torch.as_tensor(rest, dtype=kept.dtype, device=kept.device).expand(*kept.shape[:-2], *rest.shape).clone()
        out[..., list(self.source_joints), :] = kept
        copied = [d for d, q in enumerate(source_of) if q >= 0]
        out[..., copied, :] = out[..., [source_of[d] for d in copied], :]
        return out

    def from_source(self, features: torch.Tensor) -> torch.Tensor:
        """Position layouts: (..., D_source) features of ``source`` -> (..., D) joint positions, by
        FK with the global rotation and translation zeroed, the kept joints in position units."""
        if not self.is_positions:
            raise ValueError(f"{self.name} is not a joint-position representation")
        src = get_representation(self.source)
        features = torch.as_tensor(features)
        if self.keeps_orientation:
            zeroed = features.clone()
            zeroed[..., list(src.translation_dims)] = 0
        else:
            zeroed = src.zero_root(features, translation=True)
        joints = src.joints_m(zeroed)[..., list(self.source_joints), :]
        return (joints / self.position_unit_m).reshape(*features.shape[:-1], self.dim)


def _joint_positions(name: str, skeleton_name: str, source: str, joints: tuple[int, ...], keeps_orientation=False):
    """A joint-position layout in mm: the kept ``joints`` of the ``source`` rotation layout's skeleton."""
    no_rotations = dict(translation_dims=(), root_orientation_dims=(), rotation_start=0, rowvec=False)
    return Representation(
        name,
        3 * len(joints),
        skeleton_name,
        len(joints),
        **no_rotations,
        source=source,
        source_joints=joints,
        position_unit_m=1e-3,
        keeps_orientation=keeps_orientation,
    )


REPRESENTATIONS: dict[str, Representation] = {
    "smpl72": Representation("smpl72", 72, "smpl24", 24, (), (0, 1, 2), 0, False),
    "h36m99": Representation("h36m99", 99, "h36m32", 32, (0, 1, 2), (3, 4, 5), 3, True, H36M_UNIT_M),
    "cmu117": Representation("cmu117", 117, "cmu38", 38, (0, 1, 2), (3, 4, 5), 3, True, CMU_UNIT_M),
    "h36m_joints66": _joint_positions("h36m_joints66", "h36m22", "h36m99", H36M_MAO_PREDICTED),
    "cmu_joints75": _joint_positions("cmu_joints75", "cmu25", "cmu117", CMU_MAO_PREDICTED),
    "h36m_joints48": _joint_positions("h36m_joints48", "h36m16", "h36m99", H36M_DLOW_JOINTS, keeps_orientation=True),
    "cmu_joints48": _joint_positions("cmu_joints48", "cmu16", "cmu117", CMU_DLOW_JOINTS, keeps_orientation=True),
}
JOINT_REPRESENTATIONS = {"h36m99": "h36m_joints66", "cmu117": "cmu_joints75"}
"""The joint-position layout of each exponential-map layout (``shapecast pack --representation joints``)."""


@cache
def _source_fill(name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """For ``full_joints_m`` of position layout ``name``: the source skeleton's rest positions
    (J_source, 3) metres and, per source joint, the kept source joint it is copied from (-1: none,
    kept or fixed)."""
    rep = REPRESENTATIONS[name]
    skeleton = get_representation(rep.source).skeleton()
    kept = set(rep.source_joints)
    zero = [bool(np.allclose(o, 0.0)) for o in skeleton.offsets_m]
    source_of = [-1] * skeleton.num_joints
    root = skeleton.parents.index(-1)
    for d, p in enumerate(skeleton.parents):
        if d in kept or p < 0:
            continue
        twins = [
            q for q in kept if skeleton.parents[q] == p and np.allclose(skeleton.offsets_m[q], skeleton.offsets_m[d])
        ]
        if zero[d] or (rep.keeps_orientation and not twins):  # on its parent, which precedes it
            source_of[d] = p if p in kept else source_of[p]
            if rep.keeps_orientation and source_of[d] < 0:
                source_of[d] = root  # the root is at the origin, its rest position
        else:
            source_of[d] = twins[0] if twins else -1
    return skeleton.rest_positions_m(), tuple(source_of)


def get_representation(name: str) -> Representation:
    try:
        return REPRESENTATIONS[name]
    except KeyError:
        raise KeyError(f"unknown representation {name!r}; known: {', '.join(REPRESENTATIONS)}") from None
