"""One person's track in a clip's landmarks.

MediaPipe's legacy Pose follows one person and, after losing them, may come back on someone else.
``split_tracks`` cuts the sequence where the 2D body box jumps (position or size), and
``select_track`` keeps the track with the largest, most central body over time; frames of the
other tracks count as "no person".
"""

from __future__ import annotations

import numpy as np

from shapecast.video.landmarks import BODY_LANDMARKS, Landmarks

__all__ = ["body_boxes", "split_tracks", "select_track"]


def body_boxes(lm: Landmarks) -> np.ndarray:
    """(T, 4) 2D body box (x0, y0, x1, y1) in pixels over the 12 limb landmarks (nan if undetected)."""
    xy = lm.image_xy[:, list(BODY_LANDMARKS)] * np.array([lm.width, lm.height])
    box = np.concatenate([xy.min(axis=1), xy.max(axis=1)], axis=1)
    return np.where(lm.detected[:, None], box, np.nan)


def split_tracks(lm: Landmarks, jump: float = 0.5, size_ratio: float = 1.6) -> np.ndarray:
    """(T,) int track id per frame (-1 where undetected).

    A new track starts when, between consecutive detections, the box centre moves by more than
    ``jump`` times the box diagonal, or its diagonal changes by more than ``size_ratio``.
    """
    box = body_boxes(lm)
    centre = (box[:, :2] + box[:, 2:]) / 2
    diag = np.linalg.norm(box[:, 2:] - box[:, :2], axis=1)
    ids = np.full(lm.num_frames, -1)
    track, prev = -1, None
    for t in np.flatnonzero(lm.detected):
        if prev is None:
            track += 1
        else:
            d = max(diag[prev], diag[t], 1.0)
            moved = np.linalg.norm(centre[t] - centre[prev]) > jump * d
            resized = max(diag[t], 1.0) / max(diag[prev], 1.0)
            if moved or not (1 / size_ratio <= resized <= size_ratio):
                track += 1
        ids[t] = track
        prev = t
    return ids


def select_track(lm: Landmarks) -> tuple[Landmarks, int, int]:
    """Keep the largest, most central track: score = sum over its frames of box area times
    centrality (1 at the image centre, 0 at a corner). Returns (landmarks of that track only,
    number of tracks seen, chosen track id)."""
    ids = split_tracks(lm)
    n = int(ids.max()) + 1
    if n <= 1:
        return lm, n, 0
    box = body_boxes(lm)
    area = np.prod(box[:, 2:] - box[:, :2], axis=1)
    centre = (box[:, :2] + box[:, 2:]) / 2
    half_diag = np.hypot(lm.width, lm.height) / 2
    central = 1 - np.linalg.norm(centre - [lm.width / 2, lm.height / 2], axis=1) / half_diag
    scores = [np.nansum((area * central)[ids == k]) for k in range(n)]
    best = int(np.argmax(scores))
    return lm.without(ids != best), n, best
