"""The motion types: one person's motion as SMPL parameters (``Motion``), as the raw features of a
fixed non-SMPL skeleton (``SkeletonMotion``) or as a mocap rig's joint rotations (``RigMotion``).

All three share ``MotionBase``: ``representation`` (the feature layout of
``shapecast.data.representation``; None for a rig, which no model reads before retargeting),
``fps``, ``predicted_from``, ``source``, ``meta``, ``num_frames``, ``replace``, ``slice`` and
``save``. Callers ask these instead of testing the type.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from shapecast.errors import InputError
from shapecast.fileio import atomic_path

if TYPE_CHECKING:
    import torch

    from shapecast.data.representation import Representation
    from shapecast.geometry.skeleton import Skeleton

# torch, the representations and the skeletons are imported where used: ``import shapecast`` (and
# with it every CLI command) stays free of torch.

__all__ = ["MotionBase", "Motion", "SkeletonMotion", "RigMotion", "NUM_JOINTS", "NUM_BETAS", "GENDERS", "AXES"]

NUM_JOINTS = 24
NUM_BETAS = 10
GENDERS = ("neutral", "male", "female")
AXES = {"x": 0, "y": 1, "z": 2}
# No body part is this long in any length unit read right; past it the retargeter's geometry overflows.
MAX_OFFSET_M = 1e3


class MotionBase:
    """What every motion type has. Subclasses are frozen dataclasses with the fields ``fps``,
    ``source``, ``meta`` and ``predicted_from`` (index of the first predicted frame, or None if
    every frame is observed) and a ``representation``."""

    representation: str | None
    fps: float
    source: str
    meta: dict
    predicted_from: int | None

    @property
    def num_frames(self) -> int:
        raise NotImplementedError

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    @property
    def is_predicted(self) -> np.ndarray:
        """(T,) bool: True for predicted frames."""
        mask = np.zeros(self.num_frames, bool)
        if self.predicted_from is not None:
            mask[self.predicted_from :] = True
        return mask

    def replace(self, **changes):
        return replace(self, **changes)

    def slice(self, start: int, stop: int | None = None):
        """Frames ``start:stop``, ``predicted_from`` moved with them."""
        stop = self.num_frames if stop is None else stop
        pf = None if self.predicted_from is None else min(max(self.predicted_from - start, 0), stop - start)
        return replace(self, predicted_from=pf, **self._frames(slice(start, stop)))

    def _frames(self, frames: slice) -> dict:
        """The per-frame fields cut to ``frames``, as ``replace`` arguments."""
        raise NotImplementedError

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def save(self, path: str | Path, **extra: np.ndarray) -> None:
        """Write ``path`` (.npz) atomically; ``extra`` arrays are stored beside the motion keys."""
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **self.to_npz_dict(), **extra)

    def _check_timing(self) -> None:
        """Validate fps and predicted_from, and store fps as a float."""
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be > 0, got {self.fps}", self.source or None)
        if self.predicted_from is not None and not 0 <= self.predicted_from <= self.num_frames:
            raise InputError(f"predicted_from {self.predicted_from} outside 0..{self.num_frames}", self.source or None)
        object.__setattr__(self, "fps", float(self.fps))


@dataclass(frozen=True, eq=False)
class Motion(MotionBase):
    """SMPL motion of one person.

    poses: (T, 24, 3) axis-angle in radians, joint 0 is the root orientation.
    betas: (10,) SMPL shape coefficients.
    trans: (T, 3) root translation in metres (SMPL axes: Y up, facing +Z at zero rotation).
    fps: frames per second (> 0).
    predicted_from: index of the first predicted frame, or None if every frame is observed.
    """

    representation: ClassVar[str] = "smpl72"

    poses: np.ndarray
    betas: np.ndarray = field(default_factory=lambda: np.zeros(NUM_BETAS, np.float32))
    trans: np.ndarray | None = None
    fps: float = 25.0
    gender: str = "neutral"
    subject: str = ""
    action: str = ""
    source: str = ""
    predicted_from: int | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        with np.errstate(over="ignore"):  # values beyond float32 become Inf, refused below
            poses = np.asarray(self.poses, dtype=np.float32)
            betas = np.asarray(self.betas, dtype=np.float32).reshape(-1)
            trans = None if self.trans is None else np.asarray(self.trans, dtype=np.float32)
        if poses.ndim == 2 and poses.shape[1] == NUM_JOINTS * 3:
            poses = poses.reshape(-1, NUM_JOINTS, 3)
        if poses.ndim != 3 or poses.shape[1:] != (NUM_JOINTS, 3):
            raise InputError(
                f"poses must be (T, 24, 3) or (T, 72), got {tuple(np.shape(self.poses))}", self.source or None
            )
        t = poses.shape[0]
        if t < 1:
            raise InputError("motion has no frames", self.source or None)
        if betas.shape != (NUM_BETAS,):
            raise InputError(f"betas must have 10 values, got {betas.shape[0]}", self.source or None)
        trans = np.zeros((t, 3), np.float32) if trans is None else trans
        if trans.shape != (t, 3):
            raise InputError(f"trans must be ({t}, 3), got {trans.shape}", self.source or None)
        for name, arr in (("poses", poses), ("betas", betas), ("trans", trans)):
            if not np.isfinite(arr).all():
                raise InputError(f"{name} contains NaN or Inf", self.source or None)
        gender = self.gender.decode() if isinstance(self.gender, bytes) else str(self.gender)
        gender = gender.strip().lower() or "neutral"
        if gender not in GENDERS:
            raise InputError(f"gender must be one of {GENDERS}, got {gender!r}", self.source or None)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "betas", betas)
        object.__setattr__(self, "trans", trans)
        object.__setattr__(self, "gender", gender)
        self._check_timing()

    @property
    def num_frames(self) -> int:
        return self.poses.shape[0]

    @property
    def features(self) -> np.ndarray:
        """(T, 72) the smpl72 feature vectors: the poses, root first."""
        return self.poses.reshape(self.num_frames, NUM_JOINTS * 3)

    def extended(self, future: np.ndarray) -> Motion:
        """The motion with ``future`` (F, 72) smpl72 frames appended, ``predicted_from`` at the first.
        The root translation continues at the mean velocity of the last 0.2 s (features hold
        rotations only)."""
        frames = future.shape[0]
        k = min(max(1, round(0.2 * self.fps)), self.num_frames - 1)
        velocity = (self.trans[-1] - self.trans[-1 - k]) / k if k else np.zeros(3, np.float32)
        trans = self.trans[-1] + velocity * np.arange(1, frames + 1, dtype=np.float32)[:, None]
        return replace(
            self,
            poses=np.concatenate([self.poses, future.reshape(frames, NUM_JOINTS, 3)]),
            trans=np.concatenate([self.trans, trans.astype(np.float32)]),
            predicted_from=self.num_frames,
        )

    def _frames(self, frames: slice) -> dict:
        return {"poses": self.poses[frames], "trans": self.trans[frames]}

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """AMASS-style keys (poses (T, 72), betas, trans, mocap_framerate, gender) plus ours.

        ``up_axis`` "y" marks the file as shapecast's (Y up), so readers do not take it for a Z-up
        AMASS file (``shapecast.data.formats.amass``); ``shapecast.data.formats.amass.save_amass``
        writes the Z-up files other tools read."""
        return {
            "poses": self.features,
            "betas": self.betas,
            "trans": self.trans,
            "mocap_framerate": np.float64(self.fps),
            "gender": np.str_(self.gender),
            "subject": np.str_(self.subject),
            "action": np.str_(self.action),
            "source": np.str_(self.source),
            "predicted_from": np.int64(-1 if self.predicted_from is None else self.predicted_from),
            "up_axis": np.str_("y"),
        }

    @classmethod
    def load(cls, path: str | Path) -> Motion:
        """Read any motion file shapecast knows (see ``shapecast.data.formats.read_motion``)."""
        from shapecast.data.formats import read_motion

        return read_motion(path)


@dataclass(frozen=True, eq=False)
class SkeletonMotion(MotionBase):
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
    predicted_from: int | None = None

    def __post_init__(self):
        rep = self.rep
        with np.errstate(over="ignore"):  # beyond float32 becomes Inf, refused just below
            f = np.asarray(self.features, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != rep.dim:
            raise InputError(
                f"{rep.name} motion must be (T, {rep.dim}), got {tuple(np.shape(self.features))}", self.source or None
            )
        if f.shape[0] < 1:
            raise InputError("motion has no frames", self.source or None)
        if not np.isfinite(f).all():
            bad = int(np.flatnonzero(~np.isfinite(f).all(1))[0])
            raise InputError(f"NaN or Inf in frame {bad}", self.source or None)
        object.__setattr__(self, "features", f)
        self._check_timing()

    @property
    def rep(self) -> Representation:
        from shapecast.data.representation import get_representation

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

    def _features64(self) -> torch.Tensor:
        import torch

        return torch.as_tensor(self.features, dtype=torch.float64)

    def local_rotmats(self) -> torch.Tensor:
        """(T, J, 3, 3) float64 local rotations, column-vector convention."""
        return self.rep.features_to_local_rotmats(self._features64())

    def root_position_m(self) -> torch.Tensor:
        """(T, 3) float64 root position in metres."""
        return self.rep.root_position_m(self._features64())

    def joints_m(self) -> torch.Tensor:
        """(T, J, 3) float64 joint positions in metres by FK."""
        return self.rep.joints_m(self._features64())

    def drawn_joints_m(self) -> tuple[torch.Tensor, Skeleton]:
        """(T, J, 3) float64 joint positions in metres and the skeleton they move, as the renderer
        draws them: a joint-position layout on its source skeleton, the dropped joints filled in
        (``Representation.full_joints_m``); any other layout by FK on its own."""
        rep = self.rep
        if rep.is_positions:
            from shapecast.data.representation import get_representation

            return rep.full_joints_m(self._features64()), get_representation(rep.source).skeleton()
        return self.joints_m(), self.skeleton

    def as_joint_positions(self, representation: str) -> SkeletonMotion:
        """The motion in a joint-position layout computed from its own (``h36m_joints66`` from
        h36m99, ``cmu_joints75`` from cmu117): FK with the global rotation and translation zeroed."""
        from shapecast.data.representation import get_representation

        rep = get_representation(representation)
        if not rep.is_positions or rep.source != self.representation:
            raise InputError(f"{self.representation} motion cannot become {representation}", self.source or None)
        features = rep.from_source(self._features64()).numpy().astype(np.float32)
        return replace(
            self, features=features, representation=rep.name, meta={**self.meta, "positions_from": self.representation}
        )

    def extended(self, future: np.ndarray) -> SkeletonMotion:
        """The motion with ``future`` (F, D) frames appended, ``predicted_from`` at the first."""
        return replace(self, features=np.concatenate([self.features, future]), predicted_from=self.num_frames)

    def _frames(self, frames: slice) -> dict:
        return {"features": self.features[frames]}

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """features (T, D), representation, fps, predicted_from (-1: none)."""
        return {
            "features": self.features,
            "representation": np.str_(self.representation),
            "fps": np.float64(self.fps),
            "predicted_from": np.int64(-1 if self.predicted_from is None else self.predicted_from),
        }


@dataclass(frozen=True, eq=False)
class RigMotion(MotionBase):
    """Motion of any mocap rig as a skeleton plus per-frame local joint rotations: the common form
    the BVH and ASF/AMC readers (and the CMU exponential-map text) produce, and the input of
    ``shapecast.retarget``. Rotations follow shapecast's column-vector convention (see
    ``shapecast.geometry.skeleton``).

    skeleton: the rig (offsets in metres); local_rotmats: (T, J, 3, 3) float64;
    root_position_m: (T, 3) position of the root joint's rest-offset origin (the root joint sits at
    ``root_position_m + skeleton.offsets_m[0]``), in the rig's own world axes; fps > 0; up_axis:
    the rig world's up direction (``"y"``, ``"z"``, ``"-y"`` ...); joint_offsets_m: None, or
    (T, J, 3) every joint's offset from its parent at every frame, where a file animates
    translations (BVH position channels on non-root joints: root motion carried by a child of a
    static root, stretching bones); the skeleton's offsets are then their means over the frames."""

    representation: ClassVar[None] = None  # a rig's own joints: retarget it before a model reads it

    skeleton: Skeleton
    local_rotmats: torch.Tensor
    root_position_m: torch.Tensor
    fps: float
    up_axis: str = "y"
    source: str = ""
    meta: dict = field(default_factory=dict)
    predicted_from: int | None = None
    joint_offsets_m: torch.Tensor | None = None

    def __post_init__(self):
        import torch

        rot = torch.as_tensor(self.local_rotmats, dtype=torch.float64)
        pos = torch.as_tensor(self.root_position_m, dtype=torch.float64)
        j = self.skeleton.num_joints
        if rot.ndim != 4 or rot.shape[1:] != (j, 3, 3):
            raise InputError(f"rotations must be (T, {j}, 3, 3), got {tuple(rot.shape)}", self.source or None)
        if rot.shape[0] < 1:
            raise InputError("motion has no frames", self.source or None)
        if pos.shape != (rot.shape[0], 3):
            raise InputError(f"root positions must be ({rot.shape[0]}, 3), got {tuple(pos.shape)}", self.source or None)
        if not (torch.isfinite(rot).all() and torch.isfinite(pos).all()):
            raise InputError("motion contains NaN or Inf", self.source or None)
        if not np.isfinite(self.skeleton.offsets_m).all():
            raise InputError("skeleton offsets contain NaN or Inf", self.source or None)
        if self.joint_offsets_m is not None:
            offsets = torch.as_tensor(self.joint_offsets_m, dtype=torch.float64)
            if offsets.shape != (rot.shape[0], j, 3):
                raise InputError(
                    f"per-frame joint offsets must be ({rot.shape[0]}, {j}, 3), got {tuple(offsets.shape)}",
                    self.source or None,
                )
            if not torch.isfinite(offsets).all():
                raise InputError("per-frame joint offsets contain NaN or Inf", self.source or None)
            object.__setattr__(self, "joint_offsets_m", offsets)
        longest = float(np.abs(self.skeleton.offsets_m).max(initial=0.0))
        if longest > MAX_OFFSET_M:
            raise InputError(
                f"a skeleton offset of {longest:.3g} m: no body is that large (is the length unit right?)",
                self.source or None,
            )
        up = self.up_axis.strip().lower()
        if up.lstrip("+-") not in AXES:
            raise InputError(
                f"up axis must be one of x, y, z (optionally signed), got {self.up_axis!r}", self.source or None
            )
        object.__setattr__(self, "local_rotmats", rot)
        object.__setattr__(self, "root_position_m", pos)
        object.__setattr__(self, "up_axis", up)
        self._check_timing()

    @property
    def num_frames(self) -> int:
        return self.local_rotmats.shape[0]

    def forward(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Global rotations (T, J, 3, 3) and joint positions (T, J, 3) in metres, rig axes."""
        return self.skeleton.forward(self.local_rotmats, self.root_position_m, self.joint_offsets_m)

    def rescaled(self, factor: float) -> RigMotion:
        """The same motion with every length (offsets, root positions) multiplied by ``factor``."""
        from shapecast.geometry.skeleton import Skeleton

        sk = self.skeleton
        skeleton = Skeleton(sk.name, sk.joint_names, sk.parents, sk.offsets_m * factor, dict(sk.meta))
        meta = dict(self.meta)
        if "file_unit_m" in meta:
            meta["file_unit_m"] = meta["file_unit_m"] * factor
        offsets = None if self.joint_offsets_m is None else self.joint_offsets_m * factor
        return replace(
            self, skeleton=skeleton, root_position_m=self.root_position_m * factor, meta=meta, joint_offsets_m=offsets
        )

    def _frames(self, frames: slice) -> dict:
        offsets = None if self.joint_offsets_m is None else self.joint_offsets_m[frames]
        return {
            "local_rotmats": self.local_rotmats[frames],
            "root_position_m": self.root_position_m[frames],
            "meta": dict(self.meta),
            "joint_offsets_m": offsets,
        }

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        raise InputError(
            "a mocap rig's motion has no .npz form: retarget it to SMPL first (shapecast convert)", self.source or None
        )
