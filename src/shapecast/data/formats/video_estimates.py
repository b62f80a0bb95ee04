"""Readers for SMPL estimates made by GPU video tools: VIBE / PARE, 4D-Humans (PHALP), WHAM.

Each reader returns one person's ``Motion`` (the track asked for, or the longest) in shapecast's
SMPL world: Y up, facing +Z. Layouts (as those tools write them; see docs/video.md):

- VIBE / PARE ``*_output.pkl`` (joblib): ``{track_id: {"pose": (T, 72), "betas": (T, 10),
  "frame_ids": (T,), "pred_cam", "orig_cam", "joints3d", "bboxes", "verts", ...}}``; the pose is in
  the camera frame (Y down) and there is no metric translation (weak-perspective camera only).
- 4D-Humans / PHALP ``*.pkl`` (joblib, usually compressed): ``{frame_name: {"time": int, "tid": [..],
  "smpl": [{"global_orient": (1, 3, 3), "body_pose": (23, 3, 3), "betas": (10,)}, ..],
  "camera": [(3,), ..], "bbox": [..], "conf": [..], ...}}`` with the per-person lists aligned with
  ``tid``; rotations are matrices in the camera frame, ``camera`` the camera-frame translation.
- WHAM ``wham_output.pkl`` (joblib) ``{subject_id: {"pose", "trans", "pose_world", "trans_world",
  "betas", "verts", "frame_ids"}}``, or one such track as ``.npz`` with those keys. The world-frame
  pair is used when present, else the camera-frame pair. WHAM's world is gravity-aligned, Y down;
  its demo asks for ``return_y_up``, which turns it 180 degrees about x, so ``pose_world`` is
  already Y up (heading and origin: the first frame's). ``trans_world`` is not SMPL's trans but
  the hip centre's position (WHAM's SMPL layer puts the mean of its two hip keypoints at
  ``transl``); it is turned into SMPL's trans with the mean of SMPL's hip joints as that centre.
  The camera ``trans`` is SMPL's (``trans_cam`` minus that offset).

Per-frame betas are reduced to one shape by the median over the track. Frames missing inside a
track (``frame_ids`` with holes) are filled by slerp / linear interpolation. None of these files
stores the frame rate, so ``fps`` is an argument (default 30).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from shapecast.body.smpl import smpl_rest_joints_m
from shapecast.data.motion import Motion
from shapecast.data.world import change_world_frame
from shapecast.errors import InputError
from shapecast.fileio import read_npz
from shapecast.geometry.rotations import rotmat_to_rotvec, rotvec_slerp, rotvec_to_rotmat
from shapecast.safe_pickle import safe_load_pickle

PICKLE_SUFFIXES = (".pkl", ".pickle", ".joblib")
# Camera frame (x right, y down, z forward) -> SMPL world (Y up, person facing the camera faces +Z).
CAMERA_TO_WORLD = np.diag([1.0, -1.0, -1.0])


def _poses_from_any(pose, source) -> np.ndarray:
    """(T, 72) | (T, 24, 3) axis-angle or (T, 24, 3, 3) rotation matrices -> (T, 24, 3) axis-angle."""
    pose = np.asarray(pose, np.float64)
    if pose.ndim == 2 and pose.shape[1] == 72:
        return pose.reshape(-1, 24, 3)
    if pose.ndim == 3 and pose.shape[1:] == (24, 3):
        return pose
    if pose.ndim == 4 and pose.shape[1:] == (24, 3, 3):
        return rotmat_to_rotvec(torch.as_tensor(pose)).numpy()
    raise InputError(f"SMPL pose must be (T, 72), (T, 24, 3) or (T, 24, 3, 3), got {pose.shape}", source)


def camera_to_world(poses: np.ndarray, trans_m: np.ndarray, betas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Turn a camera-frame SMPL body (Y down) into the Y-up world: rotate the body about the origin.

    poses: (T, 24, 3); trans_m: (T, 3); betas: (10,) -> (poses, trans); the estimators fit the
    neutral body, so J0 is the neutral one (``shapecast.data.world.change_world_frame``).
    """
    return change_world_frame(poses, trans_m, betas, CAMERA_TO_WORLD)


def hip_centre_to_trans(poses: np.ndarray, hips_m: np.ndarray, betas: np.ndarray) -> np.ndarray:
    """(T, 3) positions of the hip centre -> (T, 3) SMPL trans placing the body there.

    poses: (T, 24, 3); betas: (10,). The hips hang off the root only, so without trans the posed
    hip centre is ``J0 + R_root @ (H - J0)``, H the rest mean of SMPL's hip joints 1 and 2.
    """
    rest = smpl_rest_joints_m(torch.as_tensor(betas, dtype=torch.float64)).numpy()
    j0, hips = rest[0], rest[1:3].mean(axis=0)
    root = rotvec_to_rotmat(torch.as_tensor(poses[:, 0])).numpy()
    return hips_m - j0 - root @ (hips - j0)


def fill_missing_frames(
    frame_ids, poses: np.ndarray, trans_m: np.ndarray, source=None
) -> tuple[np.ndarray, np.ndarray]:
    """Samples at integer ``frame_ids`` (N,) -> every frame from the first to the last id.

    poses: (N, 24, 3) -> (T, 24, 3) by slerp between the neighbouring samples; trans (N, 3) linearly.
    """
    ids = np.asarray(frame_ids).astype(np.int64).reshape(-1)
    if ids.shape[0] != poses.shape[0]:
        raise InputError(f"frame_ids has {ids.shape[0]} entries for {poses.shape[0]} poses", source)
    order = np.argsort(ids, kind="stable")
    ids, poses, trans_m = ids[order], poses[order], trans_m[order]
    if np.any(np.diff(ids) == 0):
        raise InputError("frame_ids repeats a frame", source)
    full = np.arange(ids[0], ids[-1] + 1)
    if len(full) == len(ids):
        return poses, trans_m
    hi = np.clip(np.searchsorted(ids, full), 1, len(ids) - 1)
    lo = hi - 1
    w = (full - ids[lo]) / (ids[hi] - ids[lo])
    p = rotvec_slerp(torch.as_tensor(poses[lo]), torch.as_tensor(poses[hi]), torch.as_tensor(w)[:, None].expand(-1, 24))
    t = trans_m[lo] + w[:, None] * (trans_m[hi] - trans_m[lo])
    return p.numpy(), t


def _motion(
    poses, betas_per_frame, trans_m, frame_ids, fps, source, action, camera_frame: bool, hip_centre: bool = False
) -> Motion:
    poses = _poses_from_any(poses, source)
    t = poses.shape[0]
    betas_per_frame = np.asarray(betas_per_frame, np.float64).reshape(-1, np.shape(betas_per_frame)[-1])
    betas = np.median(betas_per_frame, axis=0)[:10]
    betas = np.pad(betas, (0, 10 - len(betas)))
    trans_m = np.zeros((t, 3)) if trans_m is None else np.asarray(trans_m, np.float64).reshape(t, 3)
    if not (np.isfinite(poses).all() and np.isfinite(trans_m).all() and np.isfinite(betas).all()):
        raise InputError("SMPL estimate contains NaN or Inf", source)
    if hip_centre:
        trans_m = hip_centre_to_trans(poses, trans_m, betas)
    if camera_frame:
        poses, trans_m = camera_to_world(poses, trans_m, betas)
    if frame_ids is not None:
        poses, trans_m = fill_missing_frames(frame_ids, poses, trans_m, source)
    return Motion(poses=poses, betas=betas, trans=trans_m, fps=fps, source=str(source), action=action)


def _pick_track(tracks: dict, track, source, length) -> object:
    if not tracks:
        raise InputError("file holds no tracks", source)
    if track is not None:
        for key in tracks:
            if str(key) == str(track):
                return key
        raise InputError(f"no track {track!r}; tracks: {', '.join(map(str, tracks))}", source)
    return max(tracks, key=lambda k: length(tracks[k]))


def _need(d: dict, keys, source, what: str):
    missing = [k for k in keys if k not in d]
    if missing:
        raise InputError(f"{what} lacks {', '.join(missing)}", source)


def vibe_to_motion(data: dict, track=None, fps: float = 30.0, source="") -> Motion:
    """VIBE / PARE output dict (see module doc) -> Motion of one track (default: the longest)."""
    key = _pick_track(data, track, source, lambda d: len(d.get("frame_ids", d.get("pose", ()))))
    d = data[key]
    _need(d, ("pose", "betas"), source, f"track {key}")
    return _motion(d["pose"], d["betas"], None, d.get("frame_ids"), fps, source, f"vibe track {key}", camera_frame=True)


def wham_to_motion(data: dict, track=None, fps: float = 30.0, source="") -> Motion:
    """WHAM output (dict of tracks, or one track's dict) -> Motion, world frame when present."""
    if "pose" in data or "pose_world" in data:
        data = {0: data}
    key = _pick_track(data, track, source, lambda d: len(d.get("frame_ids", d.get("pose", ()))))
    d = data[key]
    world = "pose_world" in d
    pose_key, trans_key = ("pose_world", "trans_world") if world else ("pose", "trans")
    _need(d, (pose_key, "betas"), source, f"track {key}")
    trans = d.get(trans_key)
    return _motion(
        d[pose_key],
        d["betas"],
        trans,
        d.get("frame_ids"),
        fps,
        source,
        f"wham track {key}",
        camera_frame=not world,
        hip_centre=world and trans is not None,
    )


def _rotmats(x, n: int, source) -> np.ndarray:
    a = np.asarray(x, np.float64)
    if a.size == n * 9:
        return a.reshape(n, 3, 3)
    if a.size == n * 3:
        return rotvec_to_rotmat(torch.as_tensor(a.reshape(n, 3))).numpy()
    raise InputError(f"expected {n} rotations (matrices or axis-angle), got shape {a.shape}", source)


def phalp_to_motion(data: dict, track=None, fps: float = 30.0, source="") -> Motion:
    """4D-Humans / PHALP tracklets (frame name -> per-frame dict) -> Motion of one track."""
    frames = sorted(data.items(), key=lambda kv: (kv[1].get("time", 0), str(kv[0])))
    samples: dict = {}
    for index, (name, fr) in enumerate(frames):
        if not isinstance(fr, dict):
            raise InputError(f"frame {name!r} is not a dict", source)
        _need(fr, ("tid", "smpl"), source, f"frame {name!r}")
        tids, smpls = list(fr["tid"]), list(fr["smpl"])
        cams = list(fr.get("camera", [None] * len(tids)))
        if len(smpls) != len(tids) or len(cams) != len(tids):
            raise InputError(f"frame {name!r}: tid, smpl and camera lists differ in length", source)
        time = int(fr.get("time", index))
        for tid, smpl, cam in zip(tids, smpls, cams):
            samples.setdefault(tid, []).append((time, smpl, cam))
    key = _pick_track(samples, track, source, len)
    rows = samples[key]
    poses, betas, trans, ids = [], [], [], []
    for time, smpl, cam in rows:
        _need(smpl, ("global_orient", "body_pose", "betas"), source, f"track {key} smpl")
        mats = np.concatenate([_rotmats(smpl["global_orient"], 1, source), _rotmats(smpl["body_pose"], 23, source)])
        poses.append(mats)
        betas.append(np.asarray(smpl["betas"], np.float64).reshape(-1))
        trans.append(np.zeros(3) if cam is None else np.asarray(cam, np.float64).reshape(3))
        ids.append(time)
    return _motion(
        np.stack(poses), np.stack(betas), np.stack(trans), ids, fps, source, f"phalp track {key}", camera_frame=True
    )


def _detect_layout(data) -> str:
    if not isinstance(data, dict) or not data:
        raise InputError("not a VIBE/PARE, PHALP or WHAM result (expected a non-empty dict)")
    if "pose" in data or "pose_world" in data:
        return "wham"
    first = next(iter(data.values()))
    if isinstance(first, dict) and "smpl" in first and "tid" in first:
        return "phalp"
    if isinstance(first, dict) and ("pose_world" in first or "trans_world" in first):
        return "wham"
    if isinstance(first, dict) and "pose" in first and "betas" in first:
        return "vibe"
    raise InputError("not a VIBE/PARE, PHALP or WHAM result (unknown layout)")


_CONVERTERS = {"vibe": vibe_to_motion, "phalp": phalp_to_motion, "wham": wham_to_motion}


def is_video_estimate(path: str | Path) -> bool:
    """True for files this module reads: pickles, and ``.npz`` files with WHAM's keys."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in PICKLE_SUFFIXES:
        return True
    if suffix == ".npz":
        try:
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                keys = set(z.files)
        except Exception:
            return False
        return "poses" not in keys and ("pose_world" in keys or {"pose", "betas"} <= keys)
    return False


def read_video_estimate(path: str | Path, track=None, fps: float = 30.0, layout: str | None = None) -> Motion:
    """Read a VIBE/PARE, PHALP or WHAM result file (layout sniffed unless given) -> Motion."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", path)
    if path.suffix.lower() == ".npz":
        data = read_npz(path)
    else:
        data = safe_load_pickle(path)
    try:
        layout = layout or _detect_layout(data)
    except InputError as e:
        raise InputError(e.problem, path) from None
    if layout not in _CONVERTERS:
        raise InputError(f"unknown layout {layout!r}; one of {', '.join(_CONVERTERS)}", path)
    try:
        return _CONVERTERS[layout](data, track=track, fps=fps, source=path)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise InputError(f"malformed {layout} result ({type(e).__name__}: {e})", path) from None
