"""Offscreen rendering of motions: the free mannequin, the user's SMPL or a skeleton, ground truth
beside predictions, as GIF / MP4 / thesis-style PNG strips. No display, no GPU, no OpenGL."""

from shapecast.rendering.render import (
    THESIS_STRIP_OFFSETS,
    render_comparison,
    render_frames,
    render_skeletons,
    render_strip,
)


__all__ = ["render_comparison", "render_frames", "render_skeletons", "render_strip", "THESIS_STRIP_OFFSETS"]
