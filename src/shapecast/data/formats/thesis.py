"""The seed thesis's HDF5 file of SMPL parameters estimated from Human3.6M video (its 4.2.1.2, 4.3.1).

Top-level groups '000'..'205', one per sub-action, each with ``pose`` (cameras=4, F, 1, 72) and
``betas`` (4, F, 1, 10): one SMPL estimate per camera and frame (50 Hz video). Keys map to
subjects by the thesis's Table 1, with S5 at 176-205 as its section 4.3.1.1 says (the table's 186
is a misprint: 30 keys per subject). Inside a subject, two consecutive keys are the two
sub-actions of one action, actions in the order of its Table 2; S11 lacks Directions and Phoning.

Each camera becomes its own Motion (neutral gender, the estimator's model; no translation); its
betas are the per-camera median over frames (the per-frame estimates jitter around one shape).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from shapecast.data.formats.h36m import H36M_ACTIONS
from shapecast.data.motion import Motion
from shapecast.errors import InputError

THESIS_FPS = 50.0
# The 15 Human3.6M actions in the order of its Table 2: alphabetical.
THESIS_ACTIONS = tuple(sorted(H36M_ACTIONS))
_S11_ACTIONS = tuple(a for a in THESIS_ACTIONS if a not in ("directions", "phoning"))
_SUBJECT_BLOCKS = (("S1", 0), ("S6", 30), ("S7", 60), ("S8", 90), ("S9", 120), ("S11", 150), ("S5", 176))
NUM_KEYS = 206


def thesis_key_info(key: int) -> tuple[str, str, str]:
    """Key index 0..205 -> (subject, action, subaction "1"|"2")."""
    if not 0 <= key < NUM_KEYS:
        raise ValueError(f"key {key} outside 000..205")
    subject, start = max((b for b in _SUBJECT_BLOCKS if b[1] <= key), key=lambda b: b[1])
    actions = _S11_ACTIONS if subject == "S11" else THESIS_ACTIONS
    offset = key - start
    return subject, actions[offset // 2], str(offset % 2 + 1)


def is_thesis_h5(f: h5py.File) -> bool:
    keys = list(f.keys())
    return bool(keys) and all(k.isdigit() and len(k) == 3 for k in keys) and "pose" in f[keys[0]]


def _per_camera(arr: np.ndarray, width: int, what: str, key: str, path) -> np.ndarray:
    if arr.ndim == 4 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 3 or arr.shape[2] != width:
        raise InputError(f"group {key}: {what} must be (cameras, F, 1, {width}), got {arr.shape}", path)
    return arr


def iter_thesis_h5(path: str | Path, cameras: tuple[int, ...] | None = None) -> Iterator[tuple[str, Motion, dict]]:
    """Yield (name, Motion, extra attrs) per key and camera: name ``S1.directions_1.cam0``."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise InputError(f"not a readable HDF5 file ({e})", path) from None
    with f:
        if not is_thesis_h5(f):
            raise InputError("not the thesis layout (groups '000'..'205' with 'pose' and 'betas')", path)
        for key in sorted(f.keys()):
            subject, action, sub = thesis_key_info(int(key))
            group = f[key]
            for need in ("pose", "betas"):
                if need not in group:
                    raise InputError(f"group {key} lacks {need!r}", path)
            try:
                pose = _per_camera(np.asarray(group["pose"], np.float32), 72, "pose", key, path)
                betas = _per_camera(np.asarray(group["betas"], np.float32), 10, "betas", key, path)
            except (OSError, ValueError, TypeError) as e:
                raise InputError(f"group {key}: unreadable ({e})", path) from None
            if betas.shape[:2] != pose.shape[:2]:
                raise InputError(f"group {key}: betas {betas.shape} and pose {pose.shape} disagree", path)
            for cam in range(pose.shape[0]) if cameras is None else cameras:
                if not 0 <= cam < pose.shape[0]:
                    raise InputError(f"group {key} has no camera {cam}", path)
                name = f"{subject}.{action}_{sub}.cam{cam}"
                try:
                    motion = Motion(
                        poses=pose[cam],
                        betas=np.median(betas[cam], axis=0),
                        fps=THESIS_FPS,
                        subject=subject,
                        action=action,
                        source=f"{path}:{key}",
                    )
                except InputError as e:
                    raise InputError(f"group {key} camera {cam}: {e.problem}", path) from None
                yield name, motion, {"subaction": sub, "camera": cam, "key": key}
