"""The synthetic video clip of the video fit's tests (test_video_fit, test_live,
test_video_fit_terms_numba): landmarks made from known SMPL motion by a stand-in "detector"."""

from __future__ import annotations

import numpy as np
import torch

from shapecast.body.smpl import SMPL_PARENTS, smpl_joints_m, smpl_rest_joints_m
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import forward_kinematics
from shapecast.video import landmarks as L
from shapecast.video.landmarks import MEDIAPIPE_TO_WORLD, Landmarks

FPS = 30.0
# SMPL joint standing in for each MediaPipe landmark of the synthetic "detector".
_STAND_IN = {
    L.L_SHOULDER: 16,
    L.R_SHOULDER: 17,
    L.L_ELBOW: 18,
    L.R_ELBOW: 19,
    L.L_WRIST: 20,
    L.R_WRIST: 21,
    L.L_HIP: 1,
    L.R_HIP: 2,
    L.L_KNEE: 4,
    L.R_KNEE: 5,
    L.L_ANKLE: 7,
    L.R_ANKLE: 8,
    L.L_FOOT_INDEX: 10,
    L.R_FOOT_INDEX: 11,
    L.L_INDEX: 22,
    L.R_INDEX: 23,
    L.L_PINKY: 22,
    L.R_PINKY: 23,
}


def walking_poses(t: int) -> np.ndarray:
    s = np.arange(t) / FPS
    p = np.zeros((t, 24, 3))
    p[:, 0, 1] = 0.4 * np.sin(s)
    p[:, 1, 0] = -0.6 * np.sin(2 * np.pi * s)
    p[:, 2, 0] = 0.6 * np.sin(2 * np.pi * s)
    p[:, 4, 0] = 0.4 + 0.4 * np.sin(2 * np.pi * s)
    p[:, 5, 0] = 0.4 - 0.4 * np.sin(2 * np.pi * s)
    p[:, 16, 2] = -1.0 + 0.3 * np.sin(3 * s)
    p[:, 17, 2] = 1.0
    p[:, 18, 1] = -0.6 - 0.5 * np.sin(4 * s)
    p[:, 19, 1] = 0.8
    p[:, 15, 1] = 0.4 * np.sin(2 * s)
    return p


def synthetic_landmarks(poses, betas, noise_m=0.005, seed=0):
    """MediaPipe-like landmarks of a known SMPL body: joints, plus ears/nose on the head's frame."""
    rng = np.random.default_rng(seed)
    t = poses.shape[0]
    p = torch.as_tensor(poses, dtype=torch.float32)
    b = torch.as_tensor(betas, dtype=torch.float32)
    joints = smpl_joints_m(p, b).numpy()
    joints -= (joints[:, 1:2] + joints[:, 2:3]) / 2
    rest = smpl_rest_joints_m(b)
    offsets = torch.cat([rest[:1], rest[1:] - rest[list(SMPL_PARENTS[1:])]])
    glob = forward_kinematics(rotvec_to_rotmat(p), offsets, SMPL_PARENTS)[0].numpy()
    world = np.zeros((t, 33, 3))
    for lm, j in _STAND_IN.items():
        world[:, lm] = joints[:, j]
    head, rot = joints[:, 15], glob[:, 15]
    world[:, L.L_EAR] = head + rot @ [0.07, 0.0, 0.0]
    world[:, L.R_EAR] = head + rot @ [-0.07, 0.0, 0.0]
    world[:, L.NOSE] = head + rot @ [0.0, -0.02, 0.1]
    world += rng.normal(0, noise_m, world.shape)
    # The image: a pinhole camera (60 degrees across 512 px) 3 m in front of the hips.
    cam = world * MEDIAPIPE_TO_WORLD + [0.0, 0.0, 3.0]
    f = 256 / np.tan(np.radians(30))
    image = (f * cam[..., :2] / cam[..., 2:] + 256) / 512
    return Landmarks(world, image, np.ones((t, 33)), np.ones(t, bool), np.ones(t), 512, 512, FPS), joints


def hip_centred(poses, betas):
    j = smpl_joints_m(torch.as_tensor(poses, dtype=torch.float32), torch.as_tensor(betas, dtype=torch.float32)).numpy()
    return j - (j[:, 1:2] + j[:, 2:3]) / 2


def synthetic_clip(frames: int) -> tuple[np.ndarray, np.ndarray, Landmarks, np.ndarray]:
    """(poses (T, 24, 3), betas (10,) a tall body, its landmarks, its hip-centred joints (T, 24, 3))."""
    poses = walking_poses(frames)
    betas = np.zeros(10)
    betas[0] = 0.8
    lm, joints = synthetic_landmarks(poses, betas)
    return poses, betas, lm, joints
