"""Offscreen rendering of motions: the free mannequin, the user's SMPL or a skeleton, ground truth
beside predictions, as GIF / MP4 / thesis-style PNG strips. No display, no GPU, no OpenGL.

``render_motion`` draws any motion; ``RenderOptions`` says how; ``render_samples`` draws many
sampled futures of one motion as translucent bodies."""

from shapecast.rendering.options import THESIS_STRIP_OFFSETS, RenderOptions
from shapecast.rendering.render import (
    iter_motion_frames,
    render_comparison,
    render_frames,
    render_motion,
    render_skeletons,
    render_strip,
)
from shapecast.rendering.samples import render_samples

__all__ = [
    "render_motion",
    "iter_motion_frames",
    "render_samples",
    "RenderOptions",
    "render_comparison",
    "render_frames",
    "render_skeletons",
    "render_strip",
    "THESIS_STRIP_OFFSETS",
]
