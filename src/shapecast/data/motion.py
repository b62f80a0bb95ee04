"""``Motion``: one person's SMPL motion, validated on construction, saved as AMASS-style ``.npz``."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from shapecast.errors import InputError
from shapecast.fileio import atomic_path

NUM_JOINTS = 24
NUM_BETAS = 10
GENDERS = ("neutral", "male", "female")


@dataclass(frozen=True, eq=False)
class Motion:
    """SMPL motion of one person.

    poses: (T, 24, 3) axis-angle in radians, joint 0 is the root orientation.
    betas: (10,) SMPL shape coefficients.
    trans: (T, 3) root translation in metres (SMPL axes: Y up, facing +Z at zero rotation).
    fps: frames per second (> 0).
    predicted_from: index of the first predicted frame, or None if every frame is observed.
    """

    poses: np.ndarray
    betas: np.ndarray = field(default_factory=lambda: np.zeros(NUM_BETAS, np.float32))
    trans: np.ndarray | None = None
    fps: float = 25.0
    gender: str = "neutral"
    subject: str = ""
    action: str = ""
    source: str = ""
    predicted_from: int | None = None

    def __post_init__(self):
        with np.errstate(over="ignore"):  # values beyond float32 become Inf, refused below
            poses = np.asarray(self.poses, dtype=np.float32)
            betas = np.asarray(self.betas, dtype=np.float32).reshape(-1)
            trans = None if self.trans is None else np.asarray(self.trans, dtype=np.float32)
        if poses.ndim == 2 and poses.shape[1] == NUM_JOINTS * 3:
            poses = poses.reshape(-1, NUM_JOINTS, 3)
        if poses.ndim != 3 or poses.shape[1:] != (NUM_JOINTS, 3):
            raise InputError(f"poses must be (T, 24, 3) or (T, 72), got {tuple(np.shape(self.poses))}", self.source or None)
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
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be > 0, got {self.fps}", self.source or None)
        gender = self.gender.decode() if isinstance(self.gender, bytes) else str(self.gender)
        gender = gender.strip().lower() or "neutral"
        if gender not in GENDERS:
            raise InputError(f"gender must be one of {GENDERS}, got {gender!r}", self.source or None)
        if self.predicted_from is not None and not 0 <= self.predicted_from <= t:
            raise InputError(f"predicted_from {self.predicted_from} outside 0..{t}", self.source or None)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "betas", betas)
        object.__setattr__(self, "trans", trans)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "gender", gender)

    @property
    def num_frames(self) -> int:
        return self.poses.shape[0]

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

    def replace(self, **changes) -> "Motion":
        return replace(self, **changes)

    def slice(self, start: int, stop: int | None = None) -> "Motion":
        stop = self.num_frames if stop is None else stop
        pf = None
        if self.predicted_from is not None:
            pf = min(max(self.predicted_from - start, 0), stop - start)
        return replace(self, poses=self.poses[start:stop], trans=self.trans[start:stop], predicted_from=pf)

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """AMASS-style keys (poses (T, 72), betas, trans, mocap_framerate, gender) plus ours.

        ``up_axis`` "y" marks the file as shapecast's (Y up), so readers do not take it for a Z-up
        AMASS file (``shapecast.data.formats.amass``); ``shapecast.data.formats.amass.save_amass``
        writes the Z-up files other tools read."""
        return {
            "poses": self.poses.reshape(self.num_frames, NUM_JOINTS * 3),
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

    def save(self, path: str | Path, **extra: np.ndarray) -> None:
        """Write ``path`` (.npz) atomically; ``extra`` arrays are stored beside the motion keys."""
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **self.to_npz_dict(), **extra)

    @classmethod
    def load(cls, path: str | Path) -> "Motion":
        """Read any motion file shapecast knows (see ``shapecast.data.formats.read_motion``)."""
        from shapecast.data.formats import read_motion

        return read_motion(path)
