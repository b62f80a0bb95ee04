"""Repairs of MediaPipe's left/right labels.

MediaPipe sometimes takes a body's front for its back (then every left/right label is swapped) or
swaps the legs' labels; ``fix_front_back`` and ``fix_leg_swaps`` make a clip read one way
throughout (the legs' labels are checked on their own, after the rest of the body's). Which of the
two front/back readings is kept is decided by anatomy (``forwardness``): MediaPipe's depth stays
right when its labels are wrong, so in the wrong reading the feet, knees and elbows of its 3D body
point backwards. ``unmirror`` and ``combine_views`` join a frame's reading with its mirror image's.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from shapecast.video.landmarks import (
    BODY_LANDMARKS,
    L_ANKLE,
    L_ELBOW,
    L_FOOT_INDEX,
    L_HEEL,
    L_HIP,
    L_KNEE,
    L_SHOULDER,
    L_WRIST,
    LEGS,
    MIRROR,
    NUM_LANDMARKS,
    R_ANKLE,
    R_ELBOW,
    R_FOOT_INDEX,
    R_HEEL,
    R_HIP,
    R_KNEE,
    R_SHOULDER,
    R_WRIST,
    Landmarks,
)

__all__ = [
    "forwardness",
    "label_flips",
    "fix_front_back",
    "fix_leg_swaps",
    "unmirror",
    "combine_views",
    "StreamRepair",
    "StreamViews",
    "MIRROR_UPPER",
    "MIRROR_LEGS",
]

# A front/back mistake mirrors the head, arms and torso; MediaPipe's leg labels follow the legs'
# own image evidence (on the closed loop they were right in most such frames), so they are left
# to ``fix_leg_swaps``.
MIRROR_UPPER = MIRROR.copy()
MIRROR_UPPER[LEGS] = LEGS
MIRROR_LEGS = np.arange(NUM_LANDMARKS)
MIRROR_LEGS[LEGS] = MIRROR[LEGS]


def _relabel(lm: Landmarks, frames: np.ndarray, perm: np.ndarray) -> Landmarks:
    world, image, vis = lm.world_m.copy(), lm.image_xy.copy(), lm.visibility.copy()
    for a in (world, image, vis):
        a[frames] = a[frames][:, perm]
    return replace(lm, world_m=world, image_xy=image, visibility=vis)


def _viterbi(unary: np.ndarray, pairwise: np.ndarray) -> np.ndarray:
    """Two-state chain: unary (N, 2), pairwise (N-1, 2, 2) [previous, next] costs -> states (N,)."""
    cost, back = unary[0].copy(), np.zeros((unary.shape[0], 2), int)
    for t in range(1, unary.shape[0]):
        total = cost[:, None] + pairwise[t - 1]
        back[t] = total.argmin(axis=0)
        cost = total.min(axis=0) + unary[t]
    states = np.zeros(unary.shape[0], int)
    states[-1] = int(cost.argmin())
    for t in range(unary.shape[0] - 1, 0, -1):
        states[t - 1] = back[t, states[t]]
    return states


def _unit_np(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def forwardness(world_m: np.ndarray) -> np.ndarray:
    """(T, 33, 3) landmarks -> (T,) metres: how far the feet (heel to toe), the knees (off the
    hip-ankle line) and the forearms (off the upper arm's line) point along the body's forward
    axis (hip and shoulder lines crossed with the spine). Positive for an anatomically labelled
    body; a body whose left/right labels are swapped (front read as back) scores negative."""
    w = world_m
    lateral = _unit_np(w[:, L_HIP] - w[:, R_HIP] + w[:, L_SHOULDER] - w[:, R_SHOULDER])
    up = w[:, L_SHOULDER] + w[:, R_SHOULDER] - w[:, L_HIP] - w[:, R_HIP]
    forward = _unit_np(np.cross(lateral, up))
    score = np.zeros(w.shape[0])
    for hip, knee, ankle, heel, toe in (
        (L_HIP, L_KNEE, L_ANKLE, L_HEEL, L_FOOT_INDEX),
        (R_HIP, R_KNEE, R_ANKLE, R_HEEL, R_FOOT_INDEX),
    ):
        score += ((w[:, toe] - w[:, heel]) * forward).sum(-1)
        score += ((w[:, knee] - (w[:, hip] + w[:, ankle]) / 2) * forward).sum(-1)
    for shoulder, elbow, wrist in ((L_SHOULDER, L_ELBOW, L_WRIST), (R_SHOULDER, R_ELBOW, R_WRIST)):
        upper = _unit_np(w[:, elbow] - w[:, shoulder])
        fore = w[:, wrist] - w[:, elbow]
        score += ((fore - (fore * upper).sum(-1, keepdims=True) * upper) * forward).sum(-1)
    return np.where(np.isfinite(score), score, 0.0)


def _torso_width(lm: Landmarks, frames: np.ndarray, decisive: float) -> tuple[np.ndarray, np.ndarray]:
    """(N,) signed 2D torso width (left minus right shoulder and hip, pixels) of ``frames`` and
    (N,) whether it is wide (> ``decisive`` times its median): where its sign is meaningful."""
    x = lm.image_xy[frames, :, 0] * lm.width
    width = (x[:, L_SHOULDER] - x[:, R_SHOULDER] + x[:, L_HIP] - x[:, R_HIP]) / 2
    return width, np.abs(width) > decisive * np.median(np.abs(width))


def label_flips(lm: Landmarks, decisive: float = 0.3) -> int:
    """How often the 2D torso's left and right jump across each other over the clip (between
    frames where it is wide): each jump is a front/back reading changing (or a fast turn)."""
    det = np.flatnonzero(lm.detected)
    if det.size < 2:
        return 0
    width, wide = _torso_width(lm, det, decisive)
    sign = np.sign(width[wide])
    return int((sign[1:] != sign[:-1]).sum())


def fix_front_back(lm: Landmarks, decisive: float = 0.3) -> tuple[Landmarks, int]:
    """Undo MediaPipe taking a body's front for its back (it then swaps every left/right label).

    In the image, the left shoulder and hip lie on one side of the right ones while the body faces
    one way; a real turn passes through a narrow, side-on torso, a label swap jumps from one side
    to the other. So every sign change of the 2D torso width (left minus right, shoulders and
    hips) between frames where it is wide (> ``decisive`` times its median) toggles a reading.
    One reading is kept for the whole clip: the one whose 3D body is anatomically labelled
    (largest total ``forwardness``; MediaPipe's depth is right even where its labels are not, so
    the wrong reading's feet, knees and elbows point backwards), the majority on a tie; the other
    reading's frames get the labels of their head, arms and torso mirrored (the legs are
    ``fix_leg_swaps``'s: run it after this). Returns (landmarks, number of frames relabelled).
    """
    det = np.flatnonzero(lm.detected)
    if det.size < 2:
        return lm, 0
    width, wide = _torso_width(lm, det, decisive)
    state = np.zeros(det.size, int)
    current, last_sign = 0, 0.0
    for i in range(det.size):
        if wide[i]:
            sign = np.sign(width[i])
            if last_sign and sign != last_sign:
                current ^= 1
            last_sign = sign
        state[i] = current
    # Keeping reading 0 leaves its frames as they are and mirrors the others (which flips the sign
    # of their forwardness): its anatomical score is the signed sum.
    vote = float((forwardness(lm.world_m[det]) * np.where(state == 0, 1.0, -1.0)).sum())
    keep = int(state.mean() > 0.5) if abs(vote) < 1e-6 else int(vote < 0)
    wrong = state != keep
    return _relabel(lm, det[wrong], MIRROR_UPPER), int(wrong.sum())


def fix_leg_swaps(lm: Landmarks, swap_cost: float = 0.02) -> tuple[Landmarks, int]:
    """Undo MediaPipe swapping the two legs' labels: per frame the labelling whose 2D leg landmarks
    move least between frames (in shoulder widths; ``swap_cost`` per frame for the swapped one),
    by a two-state Viterbi chain; the minority labelling is relabelled. Returns (landmarks, frames)."""
    det = np.flatnonzero(lm.detected)
    if det.size < 2:
        return lm, 0
    px = lm.image_xy[det] * [lm.width, lm.height]
    scale = np.median(np.abs(px[:, L_SHOULDER, 0] - px[:, R_SHOULDER, 0])) + 1e-6
    readings = np.stack([px[:, LEGS], px[:, MIRROR[LEGS]]], axis=1) / scale  # (N, 2, 8, 2)
    move = np.linalg.norm(readings[:-1, :, None] - readings[1:, None, :], axis=-1).mean(-1)  # (N-1, 2, 2)
    state = _viterbi(np.tile([0.0, swap_cost], (det.size, 1)), move)
    wrong = state != int(state.mean() > 0.5)
    return _relabel(lm, det[wrong], MIRROR_LEGS), int(wrong.sum())


def unmirror(lm: Landmarks) -> Landmarks:
    """Landmarks found in the mirror images of the frames -> the same body in the frames' own terms:
    x mirrored back (image and world) and each left label swapped with its right one."""
    image = lm.image_xy[:, MIRROR] * [-1.0, 1.0] + [1.0, 0.0]
    return replace(
        lm,
        world_m=lm.world_m[:, MIRROR] * [-1.0, 1.0, 1.0],
        image_xy=np.where(lm.detected[:, None, None], image, 0.0),
        visibility=lm.visibility[:, MIRROR],
    )


def combine_views(direct: Landmarks, mirrored: Landmarks, same_person: float = 0.5) -> tuple[Landmarks, int]:
    """One landmark set from two views of each frame: the frame itself and its mirror image (mapped
    back, ``unmirror``), a flip test as in 2D pose estimation.

    MediaPipe errs differently on a view and its mirror image (on the closed loop, one view of the
    faceless mannequin had its front read as its back in about half the frames, the mirror view in
    none). Per frame where both views found the same person (2D body landmarks within
    ``same_person`` torso lengths): if they read front and back alike, their landmarks are averaged
    (the legs' labels taken from the primary view); if not, only the primary view is kept. The
    primary view is the one whose left and right jump across each other less often over the clip
    (``label_flips``; the direct one on a tie). Frames that one view alone found keep that view.
    Returns (landmarks, frames where the views read front and back differently).
    """
    a, b = (direct, mirrored) if label_flips(direct) <= label_flips(mirrored) else (mirrored, direct)
    both = a.detected & b.detected
    upper = np.setdiff1d(np.arange(NUM_LANDMARKS), LEGS)
    xy_a, xy_b = a.image_xy * [a.width, a.height], b.image_xy * [b.width, b.height]

    def gap(part: np.ndarray, other: np.ndarray) -> np.ndarray:
        return np.linalg.norm(xy_a[:, part] - xy_b[:, other], axis=-1).mean(-1)

    disagree = both & (gap(upper, MIRROR[upper]) < gap(upper, upper))
    b = _relabel(b, np.flatnonzero(both & (gap(LEGS, MIRROR[LEGS]) < gap(LEGS, LEGS))), MIRROR_LEGS)
    xy_b = b.image_xy * [b.width, b.height]
    torso = np.linalg.norm((xy_a[:, L_SHOULDER] + xy_a[:, R_SHOULDER] - xy_a[:, L_HIP] - xy_a[:, R_HIP]) / 2, axis=-1)
    body = list(BODY_LANDMARKS)
    same = np.linalg.norm(xy_a[:, body] - xy_b[:, body], axis=-1).mean(-1) < same_person * np.maximum(torso, 1.0)
    w_a = a.detected.astype(float)
    w_b = b.detected * ~(both & (disagree | ~same)) * 1.0
    total = np.maximum(w_a + w_b, 1e-12)

    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        shape = (-1,) + (1,) * (x.ndim - 1)
        return (x * w_a.reshape(shape) + y * w_b.reshape(shape)) / total.reshape(shape)

    detected = a.detected | b.detected
    combined = replace(
        a,
        world_m=mix(a.world_m, b.world_m),
        image_xy=mix(a.image_xy, b.image_xy),
        visibility=mix(a.visibility, b.visibility),
        detected=detected,
        confidence=np.where(detected, mix(a.confidence, b.confidence), 0.0),
    )
    return combined, int(disagree.sum())


class _TorsoSide:
    """The causal part of ``fix_front_back``/``label_flips`` for one stream of detections: the sign
    of the 2D torso width, a reading state toggled (``flips`` counted) where it jumps between wide
    frames (> ``decisive`` times the median width of the last ``window`` detections)."""

    def __init__(self, width_px: float, decisive: float, window: int):
        self.width_px, self.decisive, self.window = width_px, decisive, window
        self._widths: list[float] = []
        self._last_sign = 0.0
        self.state = 0
        self.flips = 0

    def update(self, image_xy: np.ndarray) -> int:
        """One detection's image landmarks (33, 2) -> its reading state (0 or 1)."""
        x = image_xy[:, 0] * self.width_px
        width = (x[L_SHOULDER] - x[R_SHOULDER] + x[L_HIP] - x[R_HIP]) / 2
        self._widths = (self._widths + [abs(width)])[-self.window :]
        if abs(width) > self.decisive * np.median(self._widths):
            sign = np.sign(width)
            if self._last_sign and sign != self._last_sign:
                self.state ^= 1
                self.flips += 1
            self._last_sign = sign
        return self.state


class StreamRepair:
    """``fix_front_back`` then ``fix_leg_swaps`` one frame at a time, from past frames only
    (``shapecast live``).

    Front/back: the reading toggles where the 2D torso width changes sign between wide frames, as
    in ``fix_front_back`` (wide: > ``decisive`` times the median of the last ``window``
    detections); the reading kept is the one the frames so far vote anatomical (their summed
    ``forwardness``), so a frame may be relabelled differently from what a clip-wide repair would
    choose, and is never revised. Legs: the forward pass of ``fix_leg_swaps``'s chain (each
    labelling's cheapest path so far), relabelled where the cheaper one is not the labelling most
    frames so far took."""

    def __init__(self, width: int, height: int, decisive: float = 0.3, swap_cost: float = 0.02, window: int = 150):
        self.size = np.array([width, height], float)
        self.swap_cost, self.window = swap_cost, window
        self._side = _TorsoSide(float(width), decisive, window)
        self._vote = 0.0  # summed forwardness of the frames read as reading 0 minus those read as 1
        self._shoulders: list[float] = []
        self._legs_prev: np.ndarray | None = None  # (2, 8, 2) previous frame's two leg readings
        self._leg_cost = np.zeros(2)
        self._leg_counts = np.zeros(2, int)
        self.relabelled_front_back = 0
        self.relabelled_legs = 0

    def __call__(
        self, world_m: np.ndarray, image_xy: np.ndarray, visibility: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One detected frame's landmarks (33, 3), (33, 2), (33,) -> the same with repaired labels."""
        state = self._side.update(image_xy)
        self._vote += float(forwardness(world_m[None])[0]) * (1.0 if state == 0 else -1.0)
        if state != (0 if self._vote >= 0 else 1):
            world_m, image_xy, visibility = world_m[MIRROR_UPPER], image_xy[MIRROR_UPPER], visibility[MIRROR_UPPER]
            self.relabelled_front_back += 1
        px = image_xy * self.size
        self._shoulders = (self._shoulders + [abs(px[L_SHOULDER, 0] - px[R_SHOULDER, 0])])[-self.window :]
        readings = np.stack([px[LEGS], px[MIRROR[LEGS]]]) / (np.median(self._shoulders) + 1e-6)  # (2, 8, 2)
        if self._legs_prev is None:
            self._leg_cost = np.array([0.0, self.swap_cost])
        else:
            move = np.linalg.norm(self._legs_prev[:, None] - readings[None, :], axis=-1).mean(
                -1
            )  # (2, 2) [previous, next]
            self._leg_cost = (self._leg_cost[:, None] + move).min(axis=0) + [0.0, self.swap_cost]
        self._legs_prev = readings
        legs = int(self._leg_cost.argmin())
        self._leg_counts[legs] += 1
        if legs != int(self._leg_counts[1] > self._leg_counts[0]):
            world_m, image_xy, visibility = world_m[MIRROR_LEGS], image_xy[MIRROR_LEGS], visibility[MIRROR_LEGS]
            self.relabelled_legs += 1
        return world_m, image_xy, visibility


class StreamViews:
    """``combine_views`` one frame at a time: the primary view is the one whose torso's left and
    right have jumped across each other less often so far (``label_flips`` over the past frames;
    the direct view on a tie)."""

    def __init__(self, width: int, height: int, decisive: float = 0.3, window: int = 150):
        self.width, self.height = width, height
        self._sides = (_TorsoSide(float(width), decisive, window), _TorsoSide(float(width), decisive, window))
        self.disagreed = 0

    def __call__(self, direct: Landmarks, mirrored: Landmarks) -> Landmarks:
        """One frame of each view (``Landmarks`` of 1 frame; ``mirrored`` already ``unmirror``-ed)
        -> the combined frame."""
        for side, view in zip(self._sides, (direct, mirrored)):
            if view.detected[0]:
                side.update(view.image_xy[0])
        first, second = (direct, mirrored) if self._sides[0].flips <= self._sides[1].flips else (mirrored, direct)
        combined, disagreed = combine_views(first, second)  # one frame: no flips, so ``first`` is primary
        self.disagreed += disagreed
        return combined
