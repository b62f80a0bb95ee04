"""The causal SMPL fit: each frame's body from its own landmarks and the bodies already fitted, so
that it is known as soon as the frame arrives (``shapecast live``).

Per detected frame, ``CausalFit.step`` minimises the offline fit's objective (``video.fit``: the
same landmark terms, limits, rest pull, twist and pose prior, with the same weights) for that
frame alone, in a few Adam steps warm-started from the previous frame's body; its temporal terms
(joint acceleration, rotation velocity, the root orientation's change) tie the frame to the two
frames fitted before it, which stay fixed: a causal smoother in the objective itself. Nothing is
revised later.

Cost: the objective, its gradient (by hand, reverse mode) and Adam's update are numba kernels in
float64 (``video.fit_terms_numba``, the twin of ``video.fit_terms``), so a step takes ~20 µs instead of the ~3 ms of
torch autograd on one frame's tiny tensors; they are compiled, or loaded from numba's cache, when a
``CausalFit`` is made. They run on the CPU whatever ``FitConfig.device`` says.

Shape: the betas of the offline fit (``fit_betas``: bone lengths' medians) over the detected frames
seen so far, re-estimated when their count reaches 1, 2, 4, ... ``betas_frames``, then fixed. The
hip widening of ``widened_hips`` follows the same frames.

Camera: the hip centre's camera position starts from the frame's linear estimate
(``hip_centre_in_camera``) blended with the previous frame's fitted position (exponential
smoothing, ``cam_smoothing``), and is optimised with the pose.

Gaps: an undetected frame repeats the last body (``fitted`` False); the segment goes on over gaps up
to ``max_gap_s``, and a longer gap starts a new one (no temporal terms across it; a new warm start
from the torso).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from shapecast.body.smpl import smpl_rest_joints_m
from shapecast.errors import InputError
from shapecast.geometry.rotations_numba import rotmat_to_rotvec
from shapecast.threads import torch_threads
from shapecast.video import fit_terms_numba as K
from shapecast.video.fit import FitResult, centred_px, fit_betas, focal_px, hip_centre_in_camera, root_from_torso
from shapecast.video.fit_terms import FitConfig, FitTargets, FitTerms, smpl_offsets, widened_hips
from shapecast.video.label_repair import StreamRepair, StreamViews
from shapecast.video.landmarks import BODY_LANDMARKS, NUM_LANDMARKS, Landmarks

__all__ = ["CausalFitConfig", "CausalFit", "FrameFit", "StreamFit", "fit_landmarks_causal", "frame_of"]


@dataclass
class CausalFitConfig:
    """steps, lr: Adam steps per frame and their rate (the camera position's is 0.2 x);
    betas_frames: detected frames the shape is estimated from; cam_smoothing: weight of the previous
    frame's camera position in the next one's start (0: the frame's own estimate); fit: the weights
    of the objective (``FitConfig``; its iterations and lr are the offline fit's and unused here)."""

    steps: int = 20  # closed loop (docs/live.md): 20 at 0.02 gives 47.5 mm against 51.4 for 6 at 0.04, at ~20 µs a step
    lr: float = 0.02
    betas_frames: int = 32
    cam_smoothing: float = 0.5
    fit: FitConfig = field(default_factory=FitConfig)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class FrameFit:
    """One frame's body: poses (24, 3) axis-angle, trans_m (3,), joints_m (24, 3) world joints,
    betas (10,) as used for it; fitted: fitted to this frame's landmarks (False: held from an
    earlier frame, or none yet); segment: id of the run of frames it belongs to (-1: none yet)."""

    poses: np.ndarray
    trans_m: np.ndarray
    joints_m: np.ndarray
    betas: np.ndarray
    fitted: bool
    segment: int


class CausalFit:
    """The causal fit of one video stream of ``width`` x ``height`` pixels at ``fps``: call ``step``
    once per frame, in order."""

    def __init__(self, width: int, height: int, fps: float, cfg: CausalFitConfig | None = None):
        self.cfg = cfg or CausalFitConfig()
        if self.cfg.steps < 1:
            raise InputError(f"steps must be >= 1, got {self.cfg.steps}")
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        # The kernels (``video.fit_terms_numba``) run on the CPU in float64; the terms are built once in it.
        self.terms = FitTerms.build(self.cfg.fit, torch.device("cpu"), torch.float64)
        self.f_px = focal_px(self.width, self.height, self.cfg.fit.field_of_view_deg)
        self._weights = K.weights_of(self.cfg.fit, self.f_px, self.fps)
        self._lr = np.full(75, self.cfg.lr)  # rotvec (72) then the hip centre's camera position (3) at 0.2 x
        self._lr[72:] *= 0.2
        self._shape_world: list[np.ndarray] = []  # detected frames for the shape, up to betas_frames
        self._shape_vis: list[np.ndarray] = []
        self.betas = np.zeros(10)
        self._set_shape()
        K.warm_up(self._kterms, self._weights)  # compiled (or loaded from numba's cache) now, not at the first frame
        self.segment = -1
        self.frame = -1
        self._last_fit = -(10**9)  # frame index of the last fitted frame
        self._history: list[
            tuple[int, np.ndarray, np.ndarray]
        ] = []  # (frame, rotvec (24, 3), absolute joints (24, 3)), last two
        self._hip_cam: np.ndarray | None = None
        self._last: FrameFit | None = None
        self._adam: tuple[np.ndarray, np.ndarray] | None = None  # Adam's moments (75,) each, carried over a segment
        self._adam_steps = 0

    def _set_shape(self) -> None:
        if self._shape_world:
            world = torch.as_tensor(np.stack(self._shape_world))
            vis = torch.as_tensor(np.stack(self._shape_vis))
            betas = fit_betas(world, vis, self.cfg.fit)
            self.rest = smpl_rest_joints_m(betas).double()
            pos_s = widened_hips(self.terms.pos_s, world, self.rest)
            self.betas = betas.numpy()
        else:
            self.rest = smpl_rest_joints_m(torch.as_tensor(self.betas)).double()
            pos_s = self.terms.pos_s
        self._kterms = K.terms_of(self.terms, pos_s, smpl_offsets(self.rest), self.cfg.fit)
        self._rest0 = self.rest[0].numpy()

    def _update_shape(self, world_m: np.ndarray, visibility: np.ndarray) -> None:
        if len(self._shape_world) >= self.cfg.betas_frames:
            return
        self._shape_world.append(world_m)
        self._shape_vis.append(visibility)
        n = len(self._shape_world)
        if n & (n - 1) == 0 or n == self.cfg.betas_frames:  # 1, 2, 4, 8, ... and the last
            self._set_shape()

    def _held(self, max_gap: int) -> FrameFit:
        """An undetected frame: the last body, not fitted; in no segment (-1) before the first body
        and once the gap is longer than ``max_gap`` frames."""
        if self._last is None:
            z = np.zeros((24, 3), np.float32)
            return FrameFit(z, np.zeros(3, np.float32), z, self.betas.astype(np.float32), False, -1)
        segment = self.segment if self.frame - self._last_fit - 1 <= max_gap else -1
        return FrameFit(self._last.poses, self._last.trans_m, self._last.joints_m, self._last.betas, False, segment)

    def step(
        self,
        world_m: np.ndarray | None,
        image_xy: np.ndarray | None = None,
        visibility: np.ndarray | None = None,
        index: int | None = None,
    ) -> FrameFit:
        """The next frame's landmarks: world_m (33, 3) metres (SMPL axes, hip-centred), image_xy
        (33, 2) fractions of width / height, visibility (33,); ``world_m`` None: no person. index:
        its frame number in the stream (default: the previous one's + 1; frames a live source
        dropped are skipped numbers, and the temporal terms span them). Landmarks with NaN or Inf
        count as no person."""
        if index is not None and index <= self.frame:
            raise InputError(f"frame numbers must increase: {index} after {self.frame}")
        self.frame = self.frame + 1 if index is None else int(index)
        max_gap = int(np.floor(self.cfg.fit.max_gap_s * self.fps + 1e-9))
        if world_m is None:
            return self._held(max_gap)
        world_m, image_xy, visibility = (np.asarray(a, np.float64) for a in (world_m, image_xy, visibility))
        if (
            world_m.shape != (NUM_LANDMARKS, 3)
            or image_xy.shape != (NUM_LANDMARKS, 2)
            or visibility.shape != (NUM_LANDMARKS,)
        ):
            raise InputError(
                f"landmarks must be (33, 3), (33, 2), (33,), got {world_m.shape}, {image_xy.shape}, {visibility.shape}"
            )
        if not (np.isfinite(world_m).all() and np.isfinite(image_xy).all() and np.isfinite(visibility).all()):
            return self._held(max_gap)
        if self.frame - self._last_fit - 1 > max_gap:  # a new segment
            self.segment += 1
            self._history.clear()
            self._hip_cam = None
        self._update_shape(world_m, visibility)
        lm = Landmarks(
            world_m[None],
            image_xy[None],
            visibility[None],
            np.ones(1, bool),
            visibility[None, list(BODY_LANDMARKS)].mean(1),
            self.width,
            self.height,
            self.fps,
        )
        fit = self._fit(lm)
        self._last_fit = self.frame
        self._last = fit
        return fit

    def _fit(self, lm: Landmarks) -> FrameFit:
        cfg = self.cfg.fit
        cam_lin, w_cam = hip_centre_in_camera(lm, cfg.field_of_view_deg)
        px = torch.as_tensor(centred_px(lm, slice(None)))
        tg = FitTargets.build(
            self.terms,
            torch.as_tensor(lm.world_m),
            torch.as_tensor(lm.visibility),
            px,
            torch.as_tensor(w_cam > 0, dtype=torch.float64),
            cfg,
        )

        # Warm start: the previous body (in this segment), else the root from the torso.
        x = np.zeros(75)  # rotvec (24, 3), then hip_cam (3,)
        if self._history:
            x[:72] = self._history[-1][1].ravel()
        else:
            rotmat_to_rotvec(root_from_torso(lm.world_m)[0], x[:3])
        cam0 = cam_lin[0] if w_cam[0] > 0 else np.array([0.0, 0.0, 3.0])
        if self._hip_cam is not None:
            cam0 = (
                self.cfg.cam_smoothing * self._hip_cam + (1 - self.cfg.cam_smoothing) * cam0
                if w_cam[0] > 0
                else self._hip_cam
            )
        x[72:] = cam0

        # Temporal terms against the two frames fitted last in this segment, which stay fixed (offline:
        # the same terms over the whole clip); over skipped frames, velocities and accelerations per
        # frame of the video, as the offline fit's across its bridged gaps.
        hist = K.history_of(self._history, self.frame)

        # One Adam for the whole segment: its moment estimates carry over from frame to frame, so a
        # few steps from the warm start move each parameter by what its recent gradients warrant.
        if self._adam is None or not self._history:
            self._adam, self._adam_steps = (np.zeros(75), np.zeros(75)), 0
        self._adam_steps = K.fit_steps(
            x,
            *self._adam,
            self._adam_steps,
            self.cfg.steps,
            self._lr,
            self._kterms,
            self._weights,
            K.targets_of(tg),
            hist,
        )

        poses = x[:72].reshape(24, 3)
        K.wrap_angles(poses)  # angles into [0, pi] (the axis-angle a rotation matrix gives) only where one left it
        joints = np.empty((24, 3))
        K.body(poses, self._kterms.offsets, self._kterms.parents, np.empty((24, 3, 3)), np.empty((24, 3, 3)), joints)
        self._hip_cam = x[72:].copy()
        hip_world = self._hip_cam * self._kterms.flip
        absolute = joints + hip_world
        self._history = (self._history + [(self.frame, poses.copy(), absolute)])[-2:]
        # SMPL's trans puts the root joint (hip-centred: joints[0]) at rest[0] + trans (as video.fit).
        trans = hip_world + joints[0] - self._rest0
        return FrameFit(
            poses=poses.astype(np.float32),
            trans_m=trans.astype(np.float32),
            joints_m=absolute.astype(np.float32),
            betas=self.betas.astype(np.float32),
            fitted=True,
            segment=self.segment,
        )


def fit_landmarks_causal(lm: Landmarks, cfg: CausalFitConfig | None = None) -> FitResult:
    """``CausalFit`` over a whole clip's landmarks, frame by frame, as a ``FitResult`` (betas: the
    final shape; every frame's body as it was fitted then). Raises InputError if no frame has a person."""
    if not lm.detected.any():
        raise InputError("no person found in any frame")
    fitter = CausalFit(lm.width, lm.height, lm.fps, cfg)
    out = []
    with torch_threads(1):  # one frame's tensors are tiny
        for t in range(lm.num_frames):
            out.append(
                fitter.step(lm.world_m[t], lm.image_xy[t], lm.visibility[t]) if lm.detected[t] else fitter.step(None)
            )
    first = int(np.flatnonzero(lm.detected)[0])
    for t in range(first):  # frames before the first detection repeat the first body, as the offline fit's
        out[t] = FrameFit(out[first].poses, out[first].trans_m, out[first].joints_m, out[first].betas, False, -1)
    return FitResult(
        poses=np.stack([f.poses for f in out]),
        betas=fitter.betas.astype(np.float32),
        trans_m=np.stack([f.trans_m for f in out]),
        fitted=np.array([f.fitted for f in out]),
        segment=np.array([f.segment if f.fitted else -1 for f in out]),
        joints_m=np.stack([f.joints_m for f in out]),
        loss={},
    )


def frame_of(lm: Landmarks, t: int) -> Landmarks:
    """Frame ``t`` of ``lm`` as one-frame ``Landmarks``."""
    one = slice(t, t + 1)
    return Landmarks(
        lm.world_m[one],
        lm.image_xy[one],
        lm.visibility[one],
        lm.detected[one],
        lm.confidence[one],
        lm.width,
        lm.height,
        lm.fps,
    )


class StreamFit:
    """The live path from one frame's MediaPipe readings to its body: the two views combined
    (``StreamViews``, where a mirror view is given), left/right labels repaired (``StreamRepair``),
    then ``CausalFit``; every stage uses past frames only."""

    def __init__(self, width: int, height: int, fps: float, cfg: CausalFitConfig | None = None):
        self.views = StreamViews(width, height)
        self.repair = StreamRepair(width, height)
        self.fit = CausalFit(width, height, fps, cfg)

    def step(self, direct: Landmarks, mirrored: Landmarks | None = None, index: int | None = None) -> FrameFit:
        """One frame's readings (one-frame ``Landmarks``; ``mirrored`` ``unmirror``-ed) and its frame
        number (``CausalFit.step``) -> its body."""
        lm = direct if mirrored is None else self.views(direct, mirrored)
        if not lm.detected[0]:
            return self.fit.step(None, index=index)
        return self.fit.step(*self.repair(lm.world_m[0], lm.image_xy[0], lm.visibility[0]), index=index)
