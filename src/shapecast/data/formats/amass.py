"""AMASS ``.npz`` motion files (SMPL, SMPL-H, SMPL-X) and shapecast's own Motion ``.npz``.

Pose vectors by width (files with ``root_orient`` (T, 3) + ``pose_body`` (T, 63) instead of
``poses`` are read as SMPL-X):
- 72 (SMPL): the 24 SMPL joints as they are.
- 156 (SMPL-H): root + 21 body joints (66 values), then 15 left-hand and 15 right-hand finger joints.
- 165 (SMPL-X): root + 21 body joints (66), jaw, left eye, right eye (9), then the two hands (90).

SMPL's joints 22/23 (left/right hand) do not exist in SMPL-H or SMPL-X: there the whole hand turns
with the wrist (joints 20/21) and the fingers articulate on their own. We set SMPL joints 22/23 to
zero rotation (a flat hand aligned with the wrist) and drop the finger/face joints; this keeps
every body joint exact. (Copying ``poses[:, :72]`` as some converters do would wrongly put the left
index finger's two joints into SMPL's hand joints.)

Betas: AMASS stores 16 (SMPL-H/X); SMPL uses the first 10. SMPL-X betas are SMPL-X's shape space
(as mannequin-x's); ``meta['body_model']`` records which model the file was fitted with.

World frame: AMASS (MoSh) is Z up (``trans`` holds the pelvis ~0.9 m up along z and the root
rotation is in that world), shapecast is Y up (``shapecast.data.world``). A file's up axis, unless
the caller gives ``up``, is: its ``up_axis`` key (``Motion.save`` writes "y"); else "y" if it has
a ``predicted_from`` key (every shapecast Motion file has written one, AMASS never does); else
"z". Z-up files are turned into Y up on read (root ``F @ R``, trans ``F @ (trans + J0) - J0``
with F = (x, y, z) -> (x, z, -y)); ``save_amass`` writes the inverse, an AMASS file other tools
read, so read -> save_amass -> read gives the same motion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapecast.data.motion import Motion
from shapecast.data.world import change_world_frame, motion_to_y_up, rotation_to_y_up
from shapecast.errors import InputError
from shapecast.fileio import atomic_path, read_npz

POSE_WIDTHS = {72: "smpl", 156: "smplh", 165: "smplx"}


def _scalar(value) -> object:
    arr = np.asarray(value)
    if arr.dtype.kind in "SU" or arr.dtype == object:
        item = arr.reshape(-1)[0] if arr.size else ""
        return item.decode(errors="replace") if isinstance(item, bytes) else str(item)
    if arr.size != 1:
        raise ValueError(f"expected one value, got shape {arr.shape}")
    return arr.reshape(-1)[0].item()


def smpl_poses_from_amass(poses: np.ndarray, source=None) -> tuple[np.ndarray, str]:
    """(T, 72|156|165) pose vectors -> ((T, 24, 3) SMPL axis-angle, body model name)."""
    if poses.ndim != 2 or poses.shape[1] not in POSE_WIDTHS:
        raise InputError(f"poses must be (T, 72), (T, 156) or (T, 165), got {poses.shape}", source)
    model = POSE_WIDTHS[poses.shape[1]]
    if model == "smpl":
        return poses.reshape(-1, 24, 3), model
    out = np.zeros((poses.shape[0], 24, 3), dtype=poses.dtype)
    out[:, :22] = poses[:, :66].reshape(-1, 22, 3)
    return out, model


# The arrays read; others (e.g. dmpls) are not.
_KEYS = (
    "poses",
    "root_orient",
    "pose_body",
    "trans",
    "betas",
    "mocap_framerate",
    "mocap_frame_rate",
    "fps",
    "gender",
    "subject",
    "action",
    "source",
    "predicted_from",
    "surface_model_type",
    "up_axis",
)


def _float32(values, key: str, path) -> np.ndarray:
    """An array of numbers as float32 (a value beyond float32 becomes Inf, which Motion refuses);
    text or objects -> InputError."""
    arr = np.asarray(values)
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{key} are not numbers ({arr.dtype})", path)
    with np.errstate(over="ignore"):
        return arr.astype(np.float32)


def read_amass_npz(path: str | Path, up: str | None = None) -> Motion:
    """AMASS / shapecast ``.npz`` -> Motion in shapecast's Y-up world (see the module docstring for
    the pose mapping and, with ``up`` None, which up axis the file is taken to have)."""
    return read_amass_npz_with_model(path, up)[0]


def file_up_axis(data: dict[str, np.ndarray], path=None) -> str:
    """The up axis of an npz's motion when the caller does not say (rule in the module docstring)."""
    if "up_axis" in data:
        try:
            return str(_scalar(data["up_axis"]))
        except ValueError as e:
            raise InputError(f"up_axis: {e}", path) from None
    return "y" if "predicted_from" in data else "z"


def read_amass_npz_with_model(path: str | Path, up: str | None = None) -> tuple[Motion, str]:
    """(Motion in the Y-up world, body model "smpl" | "smplh" | "smplx") of an AMASS / shapecast
    ``.npz``; ``up``: the file's up axis ("y" or "z"; None: by the rule of the module docstring)."""
    path = Path(path)
    data = read_npz(path, _KEYS)
    up = file_up_axis(data, path) if up is None else up
    if "poses" not in data and {"root_orient", "pose_body"} <= set(data):
        # split layout of newer AMASS SMPL-X files / processed sets: root (T, 3) + body (T, 63)
        data["poses"] = np.concatenate([np.asarray(data["root_orient"]), np.asarray(data["pose_body"])], axis=-1)
        if data["poses"].ndim != 2 or data["poses"].shape[1] != 66:
            raise InputError(f"root_orient + pose_body must be (T, 3) + (T, 63), got {data['poses'].shape}", path)
        data["poses"] = np.concatenate([data["poses"], np.zeros((len(data["poses"]), 99))], axis=1)  # as SMPL-X 165
    if "poses" not in data:
        if "betas" in data and "trans" not in data:
            raise InputError("AMASS shape file (betas and gender only, no motion)", path)
        keys = ", ".join(sorted(read_npz(path))) or "none"
        raise InputError(f"npz has no 'poses' key (keys: {keys})", path)
    poses = np.asarray(data["poses"])
    if poses.dtype.kind not in "fiu":
        raise InputError(f"poses are not numbers ({poses.dtype})", path)
    if poses.ndim == 3 and poses.shape[1:] == (24, 3):
        poses = poses.reshape(poses.shape[0], 72)
    poses, model = smpl_poses_from_amass(poses, path)
    poses = _float32(poses, "poses", path)
    t = poses.shape[0]
    fps = None
    for key in ("mocap_framerate", "mocap_frame_rate", "fps"):
        if key in data:
            try:
                fps = float(_scalar(data[key]))
            except (TypeError, ValueError) as e:
                raise InputError(f"{key}: {e}", path) from None
            break
    if fps is None:
        raise InputError("no frame rate (mocap_framerate or mocap_frame_rate)", path)
    trans = _float32(data["trans"], "trans", path) if "trans" in data else None
    if trans is not None and trans.shape != (t, 3):
        raise InputError(f"trans must be ({t}, 3), got {trans.shape}", path)
    betas = _float32(data.get("betas", np.zeros(10)), "betas", path).reshape(-1)
    if betas.shape[0] < 10:
        raise InputError(f"betas must have at least 10 values, got {betas.shape[0]}", path)
    text = {}
    for key in ("gender", "subject", "action", "source"):
        try:
            text[key] = _scalar(data[key]) if key in data else ""
        except ValueError as e:
            raise InputError(f"{key}: {e}", path) from None
    predicted_from = None
    if "predicted_from" in data:
        try:
            pf = int(_scalar(data["predicted_from"]))
        except (TypeError, ValueError, OverflowError) as e:
            raise InputError(f"predicted_from: {e}", path) from None
        predicted_from = None if pf < 0 else pf
    gender = str(text["gender"]).strip().lower()
    if "surface_model_type" in data:
        try:
            model = str(_scalar(data["surface_model_type"])).lower().replace("-", "").replace("+", "") or model
        except ValueError as e:
            raise InputError(f"surface_model_type: {e}", path) from None
    try:
        motion = Motion(
            poses=poses,
            betas=betas[:10],
            trans=trans,
            fps=fps,
            gender=gender,
            subject=str(text["subject"]),
            action=str(text["action"]),
            source=str(text["source"]) or str(path),
            predicted_from=predicted_from,
        )
        motion = motion_to_y_up(motion, up)  # after validation: no NaN reaches the rotation
    except InputError as e:  # name this file, not the original source it records
        raise InputError(e.problem, path) from None
    return motion, model


# body model -> (pose width, SMPL values kept: all 24 joints or root + 21 body joints, betas)
_SAVE_LAYOUTS = {"smpl": (72, 72, 10), "smplh": (156, 66, 16)}


def save_amass(motion: Motion, path: str | Path, body_model: str = "smplh") -> None:
    """Write ``motion`` atomically as an AMASS ``.npz`` for other tools, Z up as AMASS is.

    Keys: ``poses`` (T, 156) in SMPL-H's layout (``body_model`` "smplh": root + 21 body joints,
    fingers zero; SMPL's hand joints 22/23 have no SMPL-H joint and are dropped) or (T, 72)
    ("smpl": every joint), ``trans`` (T, 3) metres, ``betas`` (16 for SMPL-H, zero after the 10
    shapecast keeps; 10 for SMPL), ``mocap_framerate``, ``gender``; float64 as AMASS. Reading the
    file gives ``motion`` back (hand joints 22/23 zero for "smplh").
    """
    if body_model not in _SAVE_LAYOUTS:
        raise InputError(f"body model must be one of {', '.join(_SAVE_LAYOUTS)}, got {body_model!r}", path)
    width, kept, num_betas = _SAVE_LAYOUTS[body_model]
    poses, trans = change_world_frame(motion.poses, motion.trans, motion.betas, rotation_to_y_up("z").T, motion.gender)
    flat = np.zeros((motion.num_frames, width))
    flat[:, :kept] = poses.reshape(motion.num_frames, 72)[:, :kept]
    betas = np.zeros(num_betas)
    betas[:10] = motion.betas
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(
            tmp,
            poses=flat,
            trans=trans,
            betas=betas,
            mocap_framerate=np.float64(motion.fps),
            gender=np.str_(motion.gender),
        )
