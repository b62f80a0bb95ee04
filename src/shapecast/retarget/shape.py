"""SMPL betas fitted to a source rig's bone lengths (the alternative to the mean shape)."""

from __future__ import annotations

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, smpl_rest_joints_m
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.joint_map import JointMap

__all__ = ["fit_betas", "FIT_BONES"]

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
# Bones whose length rigs define alike: the long bones of the limbs, hip and shoulder width (the
# spine and neck joints sit at different places in every rig).
FIT_BONES = tuple(
    (_J[a], _J[b])
    for a, b in (
        ("left_hip", "left_knee"),
        ("right_hip", "right_knee"),
        ("left_knee", "left_ankle"),
        ("right_knee", "right_ankle"),
        ("left_shoulder", "left_elbow"),
        ("right_shoulder", "right_elbow"),
        ("left_elbow", "left_wrist"),
        ("right_elbow", "right_wrist"),
        ("left_hip", "right_hip"),
        ("left_shoulder", "right_shoulder"),
    )
)


def fit_betas(skeleton: Skeleton, joint_map: JointMap, prior_weight: float = 1e-3, steps: int = 200) -> np.ndarray:
    """(10,) betas whose SMPL rest skeleton best matches the mapped source bone lengths (metres),
    with a small pull towards the mean shape: least squares by L-BFGS through the rest joints."""
    idx = joint_map.indices(skeleton)
    rest = torch.as_tensor(skeleton.rest_positions_m(), dtype=torch.float64)
    bones = [(a, b) for a, b in FIT_BONES if idx[a] is not None and idx[b] is not None]
    target = torch.stack([(rest[idx[b]] - rest[idx[a]]).norm() for a, b in bones])
    betas = torch.zeros(10, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([betas], max_iter=steps, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        joints = smpl_rest_joints_m(betas)
        lengths = torch.stack([(joints[b] - joints[a]).norm() for a, b in bones])
        loss = ((lengths - target) ** 2).sum() + prior_weight * (betas**2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    return betas.detach().numpy().astype(np.float32)
