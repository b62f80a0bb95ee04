"""The video fit's objective as named terms, in torch (differentiable, batched over frames): the
reference of the offline fit (``video.fit``) and of its compiled one-frame twin,
``video.fit_terms_numba`` (the causal fit of ``shapecast live``), which re-implements each term
below with its gradient; ``tests/test_video_fit_terms_numba.py`` holds the twin to torch autograd of
these terms, on random poses and on landmarks of a known body.

Pipeline of one evaluation (smplx's ``lbs`` style: small steps, each a function):
1. ``smpl_positions``: local rotations -> global rotations and hip-centred joints (SMPL's FK);
2. the landmark terms (``data_terms``): ``position_term`` and ``reprojection_term`` on the matched
   joints ``pos_s @ joints``, ``direction_term`` and ``depth_order_term`` on the bones
   ``db_s @ joints - da_s @ joints``, ``head_term`` on the head joint's frame;
3. the temporal terms: ``temporal_terms`` over a clip's consecutive frames (offline),
   ``causal_temporal_terms`` of one frame against the two fitted before it (live);
4. the pose terms (``pose_terms``): ``limits_term``, ``rest_term``, ``twist_term``, ``pose_prior_term``.

Everything both implementations read is defined here once: the correspondences (``POSITIONS``,
``DIRECTIONS``, ``HEAD_VECTORS``), the joints of each pose term (``LIMITS``, ``REST_JOINTS``,
``TWIST_JOINTS``, ``HEAD``), the clamps (``MIN_DEPTH_M``, ``UNIT_EPS``) and the weights
(``FitConfig``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch

from shapecast.body.pose_prior import PosePrior
from shapecast.body.smpl import SMPL_PARENTS
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import forward_kinematics
from shapecast.video import landmarks as L
from shapecast.video.landmarks import MEDIAPIPE_TO_WORLD

__all__ = [
    "FitConfig",
    "FitTerms",
    "FitTargets",
    "POSITIONS",
    "DIRECTIONS",
    "HEAD_VECTORS",
    "HEAD",
    "BONES",
    "LIMITS",
    "REST_JOINTS",
    "TWIST_JOINTS",
    "MIN_DEPTH_M",
    "UNIT_EPS",
    "joint_limit_box",
    "correspondence_matrix",
    "widened_hips",
    "smpl_offsets",
    "smpl_positions",
    "huber",
    "position_term",
    "reprojection_term",
    "direction_term",
    "depth_order_term",
    "head_term",
    "data_terms",
    "temporal_terms",
    "causal_temporal_terms",
    "limits_term",
    "rest_term",
    "twist_term",
    "pose_prior_term",
    "pose_terms",
]


@dataclass
class FitConfig:
    """Weights and schedule of the fit (saved with every result)."""

    iterations: int = 120
    lr: float = 0.1
    max_gap_s: float = 0.5
    w_position: float = 0.1
    w_direction: float = 0.02
    w_accel: float = 2e-6  # per (m/s^2)^2 of joint acceleration
    w_rot_velocity: float = 1e-3
    w_limits: float = 10.0
    w_prior: float = 3e-2
    w_twist: float = 10.0  # spine and hip rotation about the vertical: keeps the pelvis's yaw in the pelvis
    w_root_velocity: float = 0.3
    w_depth_order: float = 10.0
    depth_margin_m: float = 0.05
    w_pose_prior: float = 2e-3  # per nat of the pose prior's negative log-likelihood; 0: off
    pose_prior: str = ""  # .npz of ``shapecast build-pose-prior``; "": the bundled one
    w_betas: float = 1e-3
    w_reprojection: float = 5.0
    huber_m: float = 0.05
    field_of_view_deg: float = 60.0
    trans_smoothing: float = 10.0
    device: str = "cpu"

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------------------------
# Correspondences: each term compares a linear combination of SMPL joints with one of landmarks.
# ---------------------------------------------------------------------------------------------

# (SMPL joints averaged, landmarks averaged, weight)
POSITIONS = [
    ((16,), (L.L_SHOULDER,), 1.0),
    ((17,), (L.R_SHOULDER,), 1.0),
    ((18,), (L.L_ELBOW,), 1.0),
    ((19,), (L.R_ELBOW,), 1.0),
    ((20,), (L.L_WRIST,), 1.0),
    ((21,), (L.R_WRIST,), 1.0),
    ((4,), (L.L_KNEE,), 1.0),
    ((5,), (L.R_KNEE,), 1.0),
    ((15,), (L.L_EAR, L.R_EAR), 1.0),  # SMPL's head joint sits about between the ears
    ((7,), (L.L_ANKLE,), 1.0),
    ((8,), (L.R_ANKLE,), 1.0),
    ((1,), (L.L_HIP,), 1.0),
    ((2,), (L.R_HIP,), 1.0),  # compared with SMPL's hip line widened (widened_hips)
]
# (SMPL from, SMPL to, landmarks from, landmarks to, weight)
# No hip line: MediaPipe's 3D hip line turns the pelvis towards the camera; the hips' 2D positions
# (reprojection) orient it better.
DIRECTIONS = [
    ((17,), (16,), (L.R_SHOULDER,), (L.L_SHOULDER,), 1.0),
    ((1, 2), (16, 17), (L.L_HIP, L.R_HIP), (L.L_SHOULDER, L.R_SHOULDER), 1.0),
    ((16, 17), (15,), (L.L_SHOULDER, L.R_SHOULDER), (L.L_EAR, L.R_EAR), 0.5),
    ((1,), (4,), (L.L_HIP,), (L.L_KNEE,), 1.0),
    ((4,), (7,), (L.L_KNEE,), (L.L_ANKLE,), 1.0),
    ((2,), (5,), (L.R_HIP,), (L.R_KNEE,), 1.0),
    ((5,), (8,), (L.R_KNEE,), (L.R_ANKLE,), 1.0),
    ((7,), (10,), (L.L_ANKLE,), (L.L_FOOT_INDEX,), 0.5),
    ((8,), (11,), (L.R_ANKLE,), (L.R_FOOT_INDEX,), 0.5),
    ((16,), (18,), (L.L_SHOULDER,), (L.L_ELBOW,), 1.0),
    ((18,), (20,), (L.L_ELBOW,), (L.L_WRIST,), 1.0),
    ((17,), (19,), (L.R_SHOULDER,), (L.R_ELBOW,), 1.0),
    ((19,), (21,), (L.R_ELBOW,), (L.R_WRIST,), 1.0),
    ((20,), (22,), (L.L_WRIST,), (L.L_PINKY, L.L_INDEX), 0.3),
    ((21,), (23,), (L.R_WRIST,), (L.R_PINKY, L.R_INDEX), 0.3),
]
# Head orientation: (vector in the head joint's frame, landmarks from, landmarks to, weight)
HEAD_VECTORS = [
    ((-1.0, 0.0, 0.0), (L.L_EAR,), (L.R_EAR,), 0.5),
    ((0.0, -0.2, 1.0), (L.L_EAR, L.R_EAR), (L.NOSE,), 0.5),
]
HEAD = 15
# Bones whose observed lengths fix the betas: (SMPL from, SMPL to, landmarks from, landmarks to).
BONES = [d[:4] for d in DIRECTIONS[0:2] + DIRECTIONS[3:7] + DIRECTIONS[9:13]]
# Anatomical ranges of each joint's local axis-angle components (radians), SMPL axes (x left,
# y up, z forward): knees flex about +x, the left elbow about -y and the right about +y.
LIMITS = {
    1: ((-2.5, 0.7), (-0.9, 0.9), (-0.6, 1.3)),
    2: ((-2.5, 0.7), (-0.9, 0.9), (-1.3, 0.6)),
    3: ((-0.5, 1.0), (-0.6, 0.6), (-0.5, 0.5)),
    6: ((-0.5, 0.8), (-0.6, 0.6), (-0.5, 0.5)),
    9: ((-0.5, 0.8), (-0.6, 0.6), (-0.5, 0.5)),
    4: ((-0.1, 2.7), (-0.3, 0.3), (-0.25, 0.25)),
    5: ((-0.1, 2.7), (-0.3, 0.3), (-0.25, 0.25)),
    7: ((-0.9, 0.9), (-0.6, 0.6), (-0.6, 0.6)),
    8: ((-0.9, 0.9), (-0.6, 0.6), (-0.6, 0.6)),
    10: ((-0.4, 0.4), (-0.3, 0.3), (-0.3, 0.3)),
    11: ((-0.4, 0.4), (-0.3, 0.3), (-0.3, 0.3)),
    12: ((-0.7, 0.9), (-1.0, 1.0), (-0.6, 0.6)),
    15: ((-0.7, 0.9), (-1.0, 1.0), (-0.6, 0.6)),
    13: ((-0.5, 0.5), (-0.5, 0.5), (-0.4, 0.6)),
    14: ((-0.5, 0.5), (-0.5, 0.5), (-0.6, 0.4)),
    16: ((-2.6, 2.6), (-2.6, 2.6), (-2.6, 2.6)),
    17: ((-2.6, 2.6), (-2.6, 2.6), (-2.6, 2.6)),
    18: ((-1.6, 1.6), (-2.7, 0.15), (-0.35, 0.35)),
    19: ((-1.6, 1.6), (-0.15, 2.7), (-0.35, 0.35)),
    20: ((-1.2, 1.2), (-1.3, 1.3), (-0.9, 0.9)),
    21: ((-1.2, 1.2), (-1.3, 1.3), (-0.9, 0.9)),
    22: ((-0.3, 0.3), (-0.3, 0.3), (-0.3, 0.3)),
    23: ((-0.3, 0.3), (-0.3, 0.3), (-0.3, 0.3)),
}
REST_JOINTS = (3, 6, 9, 10, 11, 13, 14, 22, 23)  # pulled towards rest: no landmark sees them well
TWIST_JOINTS = (1, 2, 3, 6, 9)  # their rotation about the vertical is penalised
MIN_DEPTH_M = 0.1  # a projected joint's depth is clamped here (the camera inside the body)
UNIT_EPS = 1e-6  # a direction's length is clamped here before normalising


def joint_limit_box() -> tuple[np.ndarray, np.ndarray]:
    """(24, 3) lower and upper bounds of each joint's local axis-angle (the root is free)."""
    lo = np.full((24, 3), -np.inf)
    hi = np.full((24, 3), np.inf)
    for j, ranges in LIMITS.items():
        lo[j], hi[j] = np.array(ranges).T
    return lo, hi


def _combo(n: int, *indices: int) -> np.ndarray:
    row = np.zeros(n)
    row[list(indices)] = 1.0 / len(indices)
    return row


def correspondence_matrix(rows, n: int, device, dtype) -> torch.Tensor:
    """rows: K tuples of joint (or landmark) indices -> (K, n) the averaging matrix of each."""
    return torch.tensor(np.stack([_combo(n, *r) for r in rows]), device=device, dtype=dtype)


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp(min=UNIT_EPS)


def widened_hips(pos_s: torch.Tensor, world_m: torch.Tensor, rest: torch.Tensor) -> torch.Tensor:
    """pos_s (K, 24) with the hip rows last -> the same with SMPL's hip joints pushed apart about
    their centre by the clip's median ratio of MediaPipe's hip width (world_m (N, 33, 3)) to SMPL's
    (rest (24, 3)): MediaPipe's hips sit wider, and matching them unwidened in 2D pulls the pelvis
    frontal to the camera."""
    ratio = (world_m[:, L.L_HIP] - world_m[:, L.R_HIP]).norm(dim=-1).median() / (rest[1] - rest[2]).norm()
    r = float(ratio.clamp(0.5, 3.0)) if torch.isfinite(ratio) else 1.0
    out = pos_s.clone()
    out[-2, 1], out[-2, 2] = (1 + r) / 2, (1 - r) / 2
    out[-1, 2], out[-1, 1] = (1 + r) / 2, (1 - r) / 2
    return out


@dataclass
class FitTerms:
    """The correspondences of every term as matrices (SMPL joints ``*_s`` (K, 24), landmarks ``*_l``
    (K, 33)) and the per-joint constants, built once per fit on its device; ``pos_s`` is widened at
    the hips per clip (``widened_hips``)."""

    pos_s: torch.Tensor
    pos_l: torch.Tensor
    pos_w: torch.Tensor
    da_s: torch.Tensor
    db_s: torch.Tensor
    da_l: torch.Tensor
    db_l: torch.Tensor
    dir_w: torch.Tensor
    hv: torch.Tensor
    ha_l: torch.Tensor
    hb_l: torch.Tensor
    head_w: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor
    finite: torch.Tensor
    prior_mask: torch.Tensor
    flip: torch.Tensor
    prior_nll: Callable[[torch.Tensor], torch.Tensor] | None

    @classmethod
    def build(cls, cfg: FitConfig, dev: torch.device, dt: torch.dtype) -> FitTerms:
        m = correspondence_matrix
        da_s, db_s, da_l, db_l = (m([d[k] for d in DIRECTIONS], 24 if k < 2 else 33, dev, dt) for k in range(4))
        ha_l, hb_l = (m([h[k] for h in HEAD_VECTORS], 33, dev, dt) for k in (1, 2))
        lo, hi = (torch.as_tensor(b, device=dev, dtype=dt) for b in joint_limit_box())
        finite = torch.isfinite(lo)
        prior_mask = torch.zeros(24, 1, device=dev, dtype=dt)
        prior_mask[list(REST_JOINTS)] = 1.0
        return cls(
            pos_s=m([p[0] for p in POSITIONS], 24, dev, dt),
            pos_l=m([p[1] for p in POSITIONS], 33, dev, dt),
            pos_w=torch.tensor([p[2] for p in POSITIONS], device=dev, dtype=dt),
            da_s=da_s,
            db_s=db_s,
            da_l=da_l,
            db_l=db_l,
            dir_w=torch.tensor([d[4] for d in DIRECTIONS], device=dev, dtype=dt),
            hv=_unit(torch.tensor([h[0] for h in HEAD_VECTORS], device=dev, dtype=dt)),
            ha_l=ha_l,
            hb_l=hb_l,
            head_w=torch.tensor([h[3] for h in HEAD_VECTORS], device=dev, dtype=dt),
            lo=torch.where(finite, lo, 0.0),
            hi=torch.where(finite, hi, 0.0),
            finite=finite,
            prior_mask=prior_mask,
            flip=torch.as_tensor(MEDIAPIPE_TO_WORLD, device=dev, dtype=dt),
            prior_nll=PosePrior.load(cfg.pose_prior or None).nll_function(dev, dt) if cfg.w_pose_prior > 0 else None,
        )


@dataclass
class FitTargets:
    """What the landmarks of N frames ask of the body: per term its target (N, K, ...) and weight
    (N, K) (visibility times the term's weight), and the 2D targets in pixels from the image centre."""

    pos: torch.Tensor
    w_pos: torch.Tensor
    dir: torch.Tensor
    w_dir: torch.Tensor
    sign_dz: torch.Tensor
    w_dz: torch.Tensor
    head: torch.Tensor
    w_head: torch.Tensor
    px: torch.Tensor
    w_px: torch.Tensor

    @classmethod
    def build(
        cls,
        c: FitTerms,
        world: torch.Tensor,
        vis: torch.Tensor,
        px: torch.Tensor,
        has_cam: torch.Tensor,
        cfg: FitConfig,
    ) -> FitTargets:
        """world (N, 33, 3) metres, vis (N, 33), px (N, 33, 2) pixels from the image centre, has_cam
        (N,) 1 where the frame's camera position is known (else no reprojection)."""
        w_pos = (c.pos_l @ vis.T).T * c.pos_w
        w_dir = torch.minimum(c.da_l @ vis.T, c.db_l @ vis.T).T * c.dir_w
        # Depth order: MediaPipe's depth differences along each bone are unreliable in size but mostly
        # right in sign; only a fitted bone pointing the other way (beyond a margin) is penalised.
        dz_mp = (c.db_l @ world - c.da_l @ world)[..., 2]
        return cls(
            pos=c.pos_l @ world,
            w_pos=w_pos,
            dir=_unit(c.db_l @ world - c.da_l @ world),
            w_dir=w_dir,
            sign_dz=torch.sign(dz_mp),
            w_dz=w_dir * (dz_mp.abs() > cfg.depth_margin_m),
            head=_unit(c.hb_l @ world - c.ha_l @ world),
            w_head=torch.minimum(c.ha_l @ vis.T, c.hb_l @ vis.T).T * c.head_w,
            px=c.pos_l @ px,
            w_px=w_pos * has_cam[:, None],
        )


# ---------------------------------------------------------------------------------------------
# 1. The body
# ---------------------------------------------------------------------------------------------


def smpl_offsets(rest: torch.Tensor) -> torch.Tensor:
    """rest joints (24, 3) -> (24, 3) each joint's offset from its parent (the root's zero)."""
    return torch.cat([rest[:1] * 0, rest[1:] - rest[list(SMPL_PARENTS[1:])]], dim=0)


def smpl_positions(
    rotmats: torch.Tensor, rest: torch.Tensor | None, offsets: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """rotmats (N, 24, 3, 3), rest joints (24, 3) (or their ``smpl_offsets``, made once by a caller
    that loops) -> global rotmats and hip-centred joints (N, 24, 3)."""
    glob, pos = forward_kinematics(rotmats, smpl_offsets(rest) if offsets is None else offsets, SMPL_PARENTS)
    return glob, pos - (pos[:, 1:2] + pos[:, 2:3]) / 2


# ---------------------------------------------------------------------------------------------
# 2. The landmark terms: each (N, K) summed, times its weight, / norm
# ---------------------------------------------------------------------------------------------


def huber(err: torch.Tensor, delta: float) -> torch.Tensor:
    return torch.where(err < delta, 0.5 * err**2, delta * (err - 0.5 * delta))


def position_term(matched: torch.Tensor, tg: FitTargets, norm, cfg: FitConfig) -> torch.Tensor:
    """Huber distance of the matched joints (N, K, 3) (hip-centred) to the 3D landmarks."""
    err = (matched - tg.pos).norm(dim=-1)
    return cfg.w_position * (tg.w_pos * huber(err, cfg.huber_m)).sum() / norm


def reprojection_term(
    c: FitTerms, matched: torch.Tensor, tg: FitTargets, hip_cam: torch.Tensor, f_px: float, norm, cfg: FitConfig
) -> torch.Tensor:
    """Huber distance of the matched joints (N, K, 3), seen from a pinhole (focal length f_px) with
    the hip centre at hip_cam (N, 3), to the 2D landmarks: in metres at the joint's depth, the depth
    held constant (2D landmarks are sharper than MediaPipe's 3D guesses)."""
    cam_pts = matched * c.flip + hip_cam[:, None]
    depth = cam_pts[..., 2].clamp(min=MIN_DEPTH_M)
    err2d = (f_px * cam_pts[..., :2] / depth[..., None] - tg.px).norm(dim=-1) * depth.detach() / f_px
    return cfg.w_reprojection * (tg.w_px * huber(err2d, cfg.huber_m)).sum() / norm


def direction_term(bones: torch.Tensor, tg: FitTargets, norm, cfg: FitConfig) -> torch.Tensor:
    """Unit-vector distance of the bones (N, K, 3) to the landmarks' directions."""
    return cfg.w_direction * (tg.w_dir * ((_unit(bones) - tg.dir) ** 2).sum(-1)).sum() / norm


def depth_order_term(bones: torch.Tensor, tg: FitTargets, norm, cfg: FitConfig) -> torch.Tensor:
    """A bone (N, K, 3) whose depth runs against the sign of MediaPipe's (beyond its margin): squared."""
    dz = bones[..., 2]
    return cfg.w_depth_order * (tg.w_dz * torch.relu(-dz * tg.sign_dz) ** 2).sum() / norm


def head_term(c: FitTerms, glob: torch.Tensor, tg: FitTargets, norm, cfg: FitConfig) -> torch.Tensor:
    """The head joint's frame (glob (N, 24, 3, 3)): its vectors ``hv`` against the ear axis and the
    nose direction (the head joint has no child, so only these orient it)."""
    head = (glob[:, HEAD] @ c.hv.T).transpose(-1, -2)  # (N, K, 3) unit vectors
    return cfg.w_direction * (tg.w_head * ((head - tg.head) ** 2).sum(-1)).sum() / norm


def data_terms(
    c: FitTerms,
    pos_s: torch.Tensor,
    tg: FitTargets,
    joints: torch.Tensor,
    glob: torch.Tensor,
    hip_cam: torch.Tensor,
    f_px: float,
    norm,
    cfg: FitConfig,
) -> dict[str, torch.Tensor]:
    """The landmark terms of N frames: joints (N, 24, 3) hip-centred, glob (N, 24, 3, 3) global
    rotations, hip_cam (N, 3) the hip centre in the camera; each term summed over frames / ``norm``."""
    # In this order: autograd sums a tensor's gradients in the order its uses were made.
    matched = pos_s @ joints
    terms = {
        "position": position_term(matched, tg, norm, cfg),
        "reprojection": reprojection_term(c, matched, tg, hip_cam, f_px, norm, cfg),
    }
    bones = c.db_s @ joints - c.da_s @ joints
    terms["direction"] = direction_term(bones, tg, norm, cfg)
    terms["depth_order"] = depth_order_term(bones, tg, norm, cfg)
    terms["head"] = head_term(c, glob, tg, norm, cfg)
    return terms


# ---------------------------------------------------------------------------------------------
# 3. The temporal terms
# ---------------------------------------------------------------------------------------------


def temporal_terms(
    c: FitTerms,
    rotvec: torch.Tensor,
    rotmats: torch.Tensor,
    joints: torch.Tensor,
    hip_cam: torch.Tensor,
    same1: torch.Tensor,
    same2: torch.Tensor,
    fps: float,
    norm,
    cfg: FitConfig,
) -> dict[str, torch.Tensor]:
    """Over N consecutive frames (rotvec (N, 24, 3), rotmats (N, 24, 3, 3), hip-centred joints
    (N, 24, 3), hip_cam (N, 3)): the absolute joints' acceleration in m/s^2, the rotations' velocity
    and the root orientation's change, where the frames are of one segment (same1 (N - 1,), same2
    (N - 2,) bool); / norm."""
    terms = {}
    n = rotvec.shape[0]
    if n >= 3:
        absolute = joints + (hip_cam * c.flip)[:, None]
        acc = (absolute[2:] - 2 * absolute[1:-1] + absolute[:-2]) * fps**2
        terms["accel"] = cfg.w_accel * ((acc**2).sum(-1).mean(-1) * same2).sum() / norm
    if n >= 2:
        vel = rotvec[1:] - rotvec[:-1]
        terms["rot_velocity"] = cfg.w_rot_velocity * ((vel**2).sum((-1, -2)) * same1).sum() / norm
        root_vel = ((rotmats[1:, 0] - rotmats[:-1, 0]) ** 2).sum((-1, -2))
        terms["root_velocity"] = cfg.w_root_velocity * (root_vel * same1).sum() / norm
    return terms


def causal_temporal_terms(
    c: FitTerms,
    rotvec: torch.Tensor,
    rotmats: torch.Tensor,
    joints: torch.Tensor,
    hip_cam: torch.Tensor,
    past: list,
    frame: int,
    fps: float,
    cfg: FitConfig,
) -> dict[str, torch.Tensor]:
    """``temporal_terms`` of one frame (rotvec (1, 24, 3), ...) against up to two frames fitted
    before it, which stay fixed: past, oldest first, of (frame number, rotvec (24, 3), absolute
    joints (24, 3)); across skipped frames, velocities and accelerations per frame of the video."""
    terms = {}
    h1 = past[-1] if past else None
    h2 = past[-2] if len(past) == 2 else None
    k1 = frame - h1[0] if h1 is not None else 1
    k0 = h1[0] - h2[0] if h2 is not None else 1
    if h2 is not None:
        absolute = joints[0] + hip_cam[0] * c.flip
        acc = ((absolute - h1[2]) / k1 - (h1[2] - h2[2]) / k0) / ((k1 + k0) / 2) * fps**2
        terms["accel"] = cfg.w_accel * (acc**2).sum(-1).mean()
    if h1 is not None:
        r1 = rotvec_to_rotmat(h1[1][0])
        terms["rot_velocity"] = cfg.w_rot_velocity * (((rotvec[0] - h1[1]) / k1) ** 2).sum()
        terms["root_velocity"] = cfg.w_root_velocity * (((rotmats[0, 0] - r1) / k1) ** 2).sum()
    return terms


# ---------------------------------------------------------------------------------------------
# 4. The pose terms: on rotvec (N, 24, 3) alone, / n
# ---------------------------------------------------------------------------------------------


def limits_term(c: FitTerms, rotvec: torch.Tensor, n: int, cfg: FitConfig) -> torch.Tensor:
    """Squared excess of each local axis-angle component over its anatomical box (``LIMITS``)."""
    excess = torch.relu(c.lo - rotvec) + torch.relu(rotvec - c.hi)
    return cfg.w_limits * (excess**2 * c.finite).sum() / n


def rest_term(c: FitTerms, rotvec: torch.Tensor, n: int, cfg: FitConfig) -> torch.Tensor:
    """A pull towards rest on the joints no landmark sees well (``REST_JOINTS``)."""
    return cfg.w_prior * ((rotvec**2) * c.prior_mask).sum() / n


def twist_term(rotvec: torch.Tensor, n: int, cfg: FitConfig) -> torch.Tensor:
    """Spine and hip rotation about the vertical (``TWIST_JOINTS``): the pelvis carries the yaw."""
    return cfg.w_twist * (rotvec[:, list(TWIST_JOINTS), 1] ** 2).sum() / n


def pose_prior_term(c: FitTerms, rotvec: torch.Tensor, n: int, cfg: FitConfig) -> torch.Tensor:
    """The learned pose prior's negative log-likelihood (``body.pose_prior``, as SMPLify)."""
    return cfg.w_pose_prior * c.prior_nll(rotvec).sum() / n


def pose_terms(c: FitTerms, rotvec: torch.Tensor, n: int, cfg: FitConfig) -> dict[str, torch.Tensor]:
    """The terms on the pose alone (limits, rest pull, twist, pose prior) of rotvec (N, 24, 3), / n."""
    terms = {
        "limits": limits_term(c, rotvec, n, cfg),
        "prior": rest_term(c, rotvec, n, cfg),
        "twist": twist_term(rotvec, n, cfg),
    }
    if c.prior_nll is not None:
        terms["pose_prior"] = pose_prior_term(c, rotvec, n, cfg)
    return terms
