"""Layers: one body over the output timeline, its vertices per frame, its faces and which frames
are predicted; and the facing direction the camera looks at.

The ground truth is the first layer of a clip; predictions follow, aligned to its timeline
(``shapecast.rendering.timeline``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.rendering.camera import facing_direction
from shapecast.rendering.options import BODIES, OBSERVED_COLOUR, RenderOptions
from shapecast.rendering.timeline import aligned, aligned_positions, observed_count

__all__ = ["Layer", "motion_layers", "skeleton_layers", "hips_of"]

_KEEP_VERTICES_BYTES = 256 * 2**20  # per body: keep every frame's vertices below this, else recompute


@dataclass
class Layer:
    """One body over the output timeline (T frames)."""

    name: str
    colour: np.ndarray  # (3,) colour of predicted frames (ground truth: its future)
    predicted: np.ndarray  # (T,) bool
    faces: torch.Tensor  # (F, 3)
    shadow_faces: torch.Tensor  # (F', 3) coarse faces for the shadow
    vertices: Callable[
        [np.ndarray], tuple[torch.Tensor, torch.Tensor]
    ]  # frames (n,) -> (n, V, 3) twice: points, unit normals
    facing: np.ndarray | None = None  # (3,) mean facing direction (ground truth only)

    def albedo(self, i: int, num_vertices: int) -> torch.Tensor:
        c = self.colour if self.predicted[i] else OBSERVED_COLOUR
        return torch.as_tensor(c, dtype=torch.float32).expand(num_vertices, 3)


def _vertex_source(compute: Callable, num_frames: int, num_vertices: int) -> Callable:
    """Keep all frames' vertices and normals when they fit in memory, else compute them per request."""
    if num_frames * num_vertices * 24 > _KEEP_VERTICES_BYTES:
        return compute
    verts, normals = compute(np.arange(num_frames))
    return lambda idx: _frames_of(verts, normals, idx)


def _frames_of(verts: torch.Tensor, normals: torch.Tensor, idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """Frames ``idx`` (n,) of (T, V, 3) vertices and normals (index_select: fast on strided views too)."""
    i = torch.as_tensor(idx, device=verts.device)
    return verts.index_select(0, i), normals.index_select(0, i)


def _body_layer(motion: Motion, predicted: np.ndarray, name: str, colour, opts: RenderOptions) -> Layer:
    from shapecast.body.mesh import SmplBody

    body, smpl_model, device = opts.body, opts.smpl_model, opts.device
    if body not in BODIES:
        raise InputError(f"body must be one of {BODIES}, got {body!r}")
    if body == "smpl" or (body == "skeleton" and smpl_model is not None):
        model = SmplBody(smpl_model, motion.betas, motion.gender, device=device)
        shadow, num_vertices = None, 0
    else:
        model, shadow, num_vertices = _mannequin(
            tuple(np.asarray(motion.betas, np.float32).reshape(-1).tolist()), str(device)
        )
    if body == "skeleton":
        from shapecast.body.smpl import SMPL_PARENTS

        joints = torch.as_tensor(model.joints(motion.poses, motion.trans), device=device)
        return _positions_layer(joints, SMPL_PARENTS, predicted, name, colour)
    if shadow is None:
        shadow, num_vertices = _shadow_faces(model, device)

    def compute(idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        return model.vertices_and_normals(motion.poses[idx], motion.trans[idx])

    return Layer(
        name,
        np.asarray(colour),
        predicted,
        model.faces,
        shadow,
        _vertex_source(compute, motion.num_frames, num_vertices),
    )


@lru_cache(maxsize=8)
def _mannequin(betas: tuple[float, ...], device: str):
    """The mannequin of ``betas``, its shadow faces and vertex count, built once per shape and
    device: every render call for one person (e.g. frame by frame, live) shares them."""
    from shapecast.body.mesh import MannequinBody

    model = MannequinBody(np.asarray(betas, np.float32), device=device)
    return (model, *_shadow_faces(model, device))


def _shadow_faces(model, device) -> tuple[torch.Tensor, int]:
    """A 4 cm vertex-clustered copy of the model's faces (they cast the shadow), and its vertex count."""
    from shapecast.body.mesh import cluster_faces

    rest = model.vertices(np.zeros((1, 24, 3), np.float32), np.zeros((1, 3), np.float32))[0].cpu().numpy()
    return torch.as_tensor(cluster_faces(rest, model.faces.cpu().numpy(), 0.04), device=device), rest.shape[0]


def _positions_layer(joints_m: torch.Tensor, parents, predicted: np.ndarray, name: str, colour) -> Layer:
    from shapecast.body.mesh import skeleton_mesh, vertex_normals

    verts, faces = skeleton_mesh(joints_m, parents)
    verts = verts.to(joints_m.device)
    faces = faces.to(joints_m.device)
    normals = vertex_normals(verts, faces)
    return Layer(name, np.asarray(colour), predicted, faces, faces, lambda idx: _frames_of(verts, normals, idx))


def motion_layers(
    ground_truth: Motion, predictions: Mapping[str, Motion], opts: RenderOptions
) -> tuple[list[Layer], int | None]:
    """SMPL motions -> bodies (ground truth first, facing set) and the number of observed frames."""
    n_obs = observed_count(ground_truth, predictions, opts.observed_frames)
    if n_obs is not None and not 0 <= n_obs <= ground_truth.num_frames:
        raise InputError(f"observed frames {n_obs} outside 0..{ground_truth.num_frames}", ground_truth.source or None)
    t = ground_truth.num_frames
    gt_future = np.arange(t) >= (t if n_obs is None else n_obs)
    gt_colour, colours = opts.palette()
    gt_layer = _body_layer(ground_truth, gt_future, opts.ground_truth_label, gt_colour, opts)
    gt_layer.facing = _root_facing(ground_truth)
    layers = [gt_layer]
    for j, (name, pred) in enumerate(predictions.items()):
        if pred.representation != Motion.representation:
            raise InputError(f"prediction {name!r} must be a Motion, got {type(pred).__name__}")
        motion, predicted = aligned(ground_truth, pred, name, n_obs)
        layers.append(_body_layer(motion, predicted, name, colours[j % len(colours)], opts))
    return layers, n_obs


def skeleton_layers(
    ground_truth_m: torch.Tensor,
    predictions_m: Mapping[str, torch.Tensor],
    parents: Sequence[int],
    n_obs: int | None,
    opts: RenderOptions,
) -> list[Layer]:
    """Joint positions (T, J, 3) in metres -> skeleton bodies, ground truth first, facing set
    (from ``opts.hips``; default: the root's first two children)."""
    t = ground_truth_m.shape[0]
    gt_colour, colours = opts.palette()
    layers = [
        _positions_layer(
            ground_truth_m, parents, np.arange(t) >= (t if n_obs is None else n_obs), opts.ground_truth_label, gt_colour
        )
    ]
    for j, (name, p) in enumerate(predictions_m.items()):
        full, predicted = aligned_positions(ground_truth_m, p, name, n_obs)
        layers.append(_positions_layer(full, parents, predicted, name, colours[j % len(colours)]))
    children = [c for c, q in enumerate(parents) if q == 0]
    left, right = opts.hips if opts.hips is not None else (children[0], children[1]) if len(children) >= 2 else (0, 0)
    layers[0].facing = _hips_facing(ground_truth_m.numpy(), left, right)
    return layers


def _root_facing(motion: Motion) -> np.ndarray:
    from shapecast.geometry.rotations import rotvec_to_rotmat

    return facing_direction(rotvec_to_rotmat(torch.as_tensor(motion.poses[:, 0], dtype=torch.float64)).numpy())


def hips_of(joint_names: Sequence[str]) -> tuple[int, int] | None:
    """(left, right) hip joint indices from joint names (SMPL, H3.6M, CMU, BVH styles), or None."""
    names = [n.lower() for n in joint_names]
    for part in ("upleg", "femur", "thigh", "hip"):
        left = [
            i for i, n in enumerate(names) if part in n and (n.startswith("l") or "left" in n) and "hipjoint" not in n
        ]
        right = [
            i for i, n in enumerate(names) if part in n and (n.startswith("r") or "right" in n) and "hipjoint" not in n
        ]
        if left and right:
            return left[0], right[0]
    return None


def _hips_facing(joints_m: np.ndarray, left: int, right: int) -> np.ndarray:
    """Mean facing direction from the hips: a body whose left hip is towards ``side`` faces
    ``side x up`` (left on +X: facing +Z, as SMPL)."""
    side = (joints_m[:, left] - joints_m[:, right]).mean(0)
    f = np.cross(side, [0.0, 1.0, 0.0])
    f[1] = 0
    n = np.linalg.norm(f)
    return f / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])
