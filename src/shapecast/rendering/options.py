"""``RenderOptions``, how a motion is drawn, and the colours every panel uses.

Colours: observed frames are grey-blue in every panel; the ground truth's future is blue; each
model's predicted frames have the model's own colour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

__all__ = ["RenderOptions", "OBSERVED_COLOUR", "GROUND_TRUTH_COLOUR", "MODEL_COLOURS", "THESIS_STRIP_OFFSETS", "BODIES"]

OBSERVED_COLOUR = np.array([0.70, 0.72, 0.76])
GROUND_TRUTH_COLOUR = np.array([0.27, 0.46, 0.74])
MODEL_COLOURS = (
    np.array([0.93, 0.49, 0.16]),  # orange
    np.array([0.22, 0.64, 0.36]),  # green
    np.array([0.82, 0.26, 0.45]),  # raspberry
    np.array([0.55, 0.38, 0.78]),  # purple
    np.array([0.83, 0.68, 0.12]),  # mustard
    np.array([0.13, 0.62, 0.70]),  # teal
    np.array([0.60, 0.40, 0.25]),  # brown
    np.array([0.93, 0.52, 0.72]),  # pink
    np.array([0.50, 0.56, 0.16]),  # olive
    np.array([0.36, 0.20, 0.52]),  # dark violet
)
THESIS_STRIP_OFFSETS = (2, 4, 8, 10, 20, 30, 40, 50)
BODIES = ("mannequin", "smpl", "skeleton")
GROUND_TRUTH = "ground truth"


@dataclass(frozen=True)
class RenderOptions:
    """How ``shapecast.rendering.render_motion`` draws; None picks the output's default.

    size: panel height in pixels (512 for animations, 256 for strips; strip cells are 3/4 as wide).
    fps: output rate of an animation (frames are skipped to reach it; None = the motion's).
    frames: the ground truth's frames an animation shows (a slice or indices; None = all).
    body: "mannequin" (free; shaped by the betas read as SMPL-X betas), "smpl" (needs
    ``smpl_model`` or $SHAPECAST_SMPL_DIR) or "skeleton"; motions of other skeletons are always
    skeletons. layout: "side" (one panel per motion) or "overlay" (one panel).
    observed_frames: where the observed input ends (None: the motion's ``predicted_from``).
    antialias: draw each panel 1-4 times larger and average it down (1 for animations, 2 for strips).
    ground_truth_label: the first panel's name; anything but "ground truth" marks the reference as
    a forecast itself (its frames after ``predicted_from`` are "predicted", in a model colour).
    labels: name, frame, time and status on every panel. azimuth_deg: where the camera stands, in
    degrees to the left of the ground truth's facing. offsets: a strip's frames after the last
    observed one. hips: (left, right) joint indices of a skeleton, for its facing direction.
    """

    size: int | None = None
    fps: float | None = None
    frames: slice | Sequence[int] | None = None
    body: str = "mannequin"
    smpl_model: str | Path | None = None
    layout: str = "side"
    observed_frames: int | None = None
    antialias: int | None = None
    ground_truth_label: str = GROUND_TRUTH
    labels: bool = True
    progress: bool = True
    device: str | torch.device = "cpu"
    azimuth_deg: float = 30.0
    offsets: Sequence[int] = THESIS_STRIP_OFFSETS
    hips: tuple[int, int] | None = None

    def palette(self) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """(the reference's colour, the predictions' colours): a reference that is itself a
        forecast (e.g. ``predict --render``) takes the first model colour."""
        if self.ground_truth_label == GROUND_TRUTH:
            return GROUND_TRUTH_COLOUR, MODEL_COLOURS
        return MODEL_COLOURS[0], MODEL_COLOURS[1:] + MODEL_COLOURS[:1]
