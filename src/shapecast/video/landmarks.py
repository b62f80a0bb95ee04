"""``Landmarks``: MediaPipe Pose's 33 body landmarks per frame of one person, and the layout's
indices. Found by ``shapecast.video.mediapipe_pose``, repaired by ``shapecast.video.label_repair``,
one person's track kept by ``shapecast.video.tracking``.

Coordinates: MediaPipe's world landmarks are metres, origin between the hips, camera-aligned axes
(x right, y down, z away from the camera). We return them in SMPL's world (Y up; a person facing the
camera faces +Z): ``(x, -y, -z)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

NUM_LANDMARKS = 33
# MediaPipe Pose landmark indices used by the fit.
NOSE, L_EAR, R_EAR = 0, 7, 8
L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = 11, 12, 13, 14, 15, 16
L_PINKY, R_PINKY, L_INDEX, R_INDEX = 17, 18, 19, 20
L_HIP, R_HIP, L_KNEE, R_KNEE, L_ANKLE, R_ANKLE = 23, 24, 25, 26, 27, 28
L_HEEL, R_HEEL, L_FOOT_INDEX, R_FOOT_INDEX = 29, 30, 31, 32
BODY_LANDMARKS = (
    L_SHOULDER,
    R_SHOULDER,
    L_ELBOW,
    R_ELBOW,
    L_WRIST,
    R_WRIST,
    L_HIP,
    R_HIP,
    L_KNEE,
    R_KNEE,
    L_ANKLE,
    R_ANKLE,
)
MEDIAPIPE_TO_WORLD = np.array([1.0, -1.0, -1.0])

# Each landmark's mirror image (left <-> right).
MIRROR = np.arange(NUM_LANDMARKS)
for _a, _b in ((1, 4), (2, 5), (3, 6), (7, 8), (9, 10), *((k, k + 1) for k in range(11, 33, 2))):
    MIRROR[_a], MIRROR[_b] = _b, _a
LEGS = np.arange(L_KNEE, NUM_LANDMARKS)  # knees, ankles, heels, foot tips


@dataclass(frozen=True)
class Landmarks:
    """Per-frame landmarks of one person; rows of frames without a detection are zero.

    world_m: (T, 33, 3) metres, hip-centred, SMPL world axes (Y up, facing +Z).
    image_xy: (T, 33, 2) image position as a fraction of width / height (may leave [0, 1]).
    visibility: (T, 33) MediaPipe's per-landmark visibility in [0, 1].
    detected: (T,) bool; confidence: (T,) mean visibility of the 12 limb landmarks (0 if none).
    width, height: frame size in pixels; fps: frames per second of the video.
    """

    world_m: np.ndarray
    image_xy: np.ndarray
    visibility: np.ndarray
    detected: np.ndarray
    confidence: np.ndarray
    width: int
    height: int
    fps: float

    @property
    def num_frames(self) -> int:
        return int(self.detected.shape[0])

    def without(self, frames: np.ndarray) -> Landmarks:
        """Copy with the frames where ``frames`` (T,) bool is True marked as not detected."""
        keep = self.detected & ~frames
        z = ~keep
        return replace(
            self,
            world_m=np.where(z[:, None, None], 0.0, self.world_m),
            image_xy=np.where(z[:, None, None], 0.0, self.image_xy),
            visibility=np.where(z[:, None], 0.0, self.visibility),
            detected=keep,
            confidence=np.where(z, 0.0, self.confidence),
        )
