"""``SkeletonMotion``: motion of a fixed non-SMPL skeleton (H3.6M-32, CMU-38), kept in the raw
feature layout of its files (see ``shapecast.data.representation``)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch

from shapecast.data.representation import Representation, get_representation
from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton


@dataclass(frozen=True, eq=False)
class SkeletonMotion:
    """features: (T, D) float32 raw per-frame vectors of ``representation`` (``h36m99``, ``cmu117``,
    or the joint positions ``h36m_joints66``, ``cmu_joints75``).

    The representation gives the skeleton, the translation/root columns and the FK conversions;
    ``local_rotmats`` / ``root_position_m`` / ``joints_m`` are derived views.
    """

    features: np.ndarray
    representation: str
    fps: float
    subject: str = ""
    action: str = ""
    subaction: str = ""
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        rep = get_representation(self.representation)
        with np.errstate(over="ignore"):  # beyond float32 becomes Inf, refused just below
            f = np.asarray(self.features, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != rep.dim:
            raise InputError(f"{rep.name} motion must be (T, {rep.dim}), got {tuple(np.shape(self.features))}", self.source or None)
        if f.shape[0] < 1:
            raise InputError("motion has no frames", self.source or None)
        if not np.isfinite(f).all():
            bad = int(np.flatnonzero(~np.isfinite(f).all(1))[0])
            raise InputError(f"NaN or Inf in frame {bad}", self.source or None)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be > 0, got {self.fps}", self.source or None)
        object.__setattr__(self, "features", f)
        object.__setattr__(self, "fps", float(self.fps))

    @property
    def rep(self) -> Representation:
        return get_representation(self.representation)

    @property
    def skeleton(self) -> Skeleton:
        return self.rep.skeleton()

    @property
    def num_frames(self) -> int:
        return self.features.shape[0]

    @property
    def num_joints(self) -> int:
        return self.rep.num_joints

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    def local_rotmats(self) -> torch.Tensor:
        """(T, J, 3, 3) float64 local rotations, column-vector convention."""
        return self.rep.features_to_local_rotmats(torch.as_tensor(self.features, dtype=torch.float64))

    def root_position_m(self) -> torch.Tensor:
        """(T, 3) float64 root position in metres."""
        return self.rep.root_position_m(torch.as_tensor(self.features, dtype=torch.float64))

    def joints_m(self) -> torch.Tensor:
        """(T, J, 3) float64 joint positions in metres by FK."""
        return self.rep.joints_m(torch.as_tensor(self.features, dtype=torch.float64))

    def as_joint_positions(self, representation: str) -> "SkeletonMotion":
        """The motion in a joint-position layout computed from its own (``h36m_joints66`` from
        h36m99, ``cmu_joints75`` from cmu117): FK with the global rotation and translation zeroed."""
        rep = get_representation(representation)
        if not rep.is_positions or rep.source != self.representation:
            raise InputError(f"{self.representation} motion cannot become {representation}", self.source or None)
        features = rep.from_source(torch.as_tensor(self.features, dtype=torch.float64)).numpy().astype(np.float32)
        return replace(self, features=features, representation=rep.name, meta={**self.meta, "positions_from": self.representation})

    def replace(self, **changes) -> "SkeletonMotion":
        return replace(self, **changes)

    def slice(self, start: int, stop: int | None = None) -> "SkeletonMotion":
        return replace(self, features=self.features[start:stop])
