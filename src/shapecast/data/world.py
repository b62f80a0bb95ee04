"""World frames: shapecast's is SMPL's (Y up, the rest body facing +Z, its left on +X).

A motion recorded in another frame comes in by one rotation ``F`` of the whole world
(``p_shapecast = F @ p_source``, column vectors), the rotation about x that takes the source's up
axis to +y (x is kept):

- ``"y"``: identity (shapecast's own files, BVH, H3.6M/CMU text).
- ``"z"``: (x, y, z) -> (x, z, -y), -90 degrees about x (AMASS / MoSh, Blender): a body standing
  along +z stands along +y.
"""

from __future__ import annotations

import numpy as np
import torch

from shapecast.body.smpl import smpl_rest_joints_m
from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.geometry.rotations import rotmat_to_rotvec, rotvec_to_rotmat

__all__ = ["UP_AXES", "rotation_to_y_up", "change_world_frame", "motion_to_y_up"]

UP_AXES = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
}


def rotation_to_y_up(up: str, source=None) -> np.ndarray:
    """(3, 3) rotation taking a world whose up axis is ``up`` ("y" or "z") to shapecast's."""
    key = str(up).strip().lower()
    if key not in UP_AXES:
        raise InputError(f"up axis must be one of {', '.join(UP_AXES)}, got {up!r}", source)
    return UP_AXES[key].copy()


def change_world_frame(poses, trans, betas, rotation, gender: str = "neutral") -> tuple[np.ndarray, np.ndarray]:
    """Turn a whole SMPL motion by the world rotation F = ``rotation`` (new = F @ old).

    poses: (T, 24, 3) axis-angle, root first; trans: (T, 3) metres; betas: (10,); rotation: (3, 3).
    Returns (poses (T, 24, 3), trans (T, 3)) float64; only the root rotation and trans change.
    SMPL turns the root about its rest joint J0(betas) and then adds trans, so the turned body has
    root ``F @ R_root`` and trans ``F @ (trans + J0) - J0``. J0 is ``smpl_rest_joints_m``'s for
    ``betas`` and ``gender`` (the body mesh's; one for all genders with the default mannequin), so
    the joints are exactly the old ones turned by F.
    """
    f = np.asarray(rotation, np.float64)
    poses = np.array(poses, np.float64)
    trans = np.asarray(trans, np.float64)
    root = torch.as_tensor(f) @ rotvec_to_rotmat(torch.as_tensor(poses[:, 0]))
    poses[:, 0] = rotmat_to_rotvec(root).numpy()
    j0 = smpl_rest_joints_m(torch.as_tensor(np.asarray(betas, np.float64)), gender=gender)[0].numpy()
    return poses, (trans + j0) @ f.T - j0


def motion_to_y_up(motion: Motion, up: str) -> Motion:
    """A Motion recorded in a world whose up axis is ``up`` -> the same motion in shapecast's frame."""
    f = rotation_to_y_up(up, motion.source or None)
    if np.array_equal(f, np.eye(3)):
        return motion
    poses, trans = change_world_frame(motion.poses, motion.trans, motion.betas, f, motion.gender)
    return motion.replace(poses=poses, trans=trans)
