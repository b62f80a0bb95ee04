"""The live path's persistent mannequin renderer draws what ``render_frames`` draws for the same frame."""

import numpy as np

from shapecast.data.formats import read_any
from shapecast.data.motion import Motion
from shapecast.rendering import render_frames
from shapecast.rendering.live import LiveRenderer
from shapecast.rendering.scene import TILE_M


def _reference(poses, trans, betas, ghost_poses, ghost_trans, size):
    """One frame the way ``shapecast live`` drew it before LiveRenderer: render_frames anew."""
    now = Motion(poses=np.stack([poses, poses]), betas=betas, trans=np.stack([trans, trans]), predicted_from=1)
    pred = Motion(
        poses=np.stack([poses, ghost_poses]), betas=betas, trans=np.stack([trans, ghost_trans]), predicted_from=1
    )
    return render_frames(
        now, {"forecast": pred}, size=size, body="mannequin", layout="overlay", frames=[1], labels=False
    )[0]


def _mismatch(a, b):
    """Fraction of pixels that differ by more than 8 levels in some channel."""
    return float((np.abs(a.astype(int) - b.astype(int)).max(-1) > 8).mean())


def test_live_renderer_frames_match_render_frames():
    m = read_any("src/shapecast/sample_data/cmu_smpl.h5", sequence="test.basketball_1")
    size = 128
    r = LiveRenderer(m.betas, size)
    first = r.draw(m.poses[0], m.trans[0], m.poses[10], m.trans[10])
    assert first.shape == (size, size, 3) and first.dtype == np.uint8
    assert _mismatch(first, _reference(m.poses[0], m.trans[0], m.betas, m.poses[10], m.trans[10], size)) < 0.002
    # A step aside: the camera stands still.
    eye_m = r.camera.eye
    step = np.array([0.2, 0.0, 0.1], np.float32)
    r.draw(m.poses[0], m.trans[0] + step, m.poses[10], m.trans[10] + step)
    np.testing.assert_array_equal(r.camera.eye, eye_m)
    # The same body two floor tiles further: the camera moves to look at it, so the frame is the one
    # render_frames makes for it (its camera too sits at the same offset from the body), up to
    # scattered pixels where the two bodies' surfaces coincide (z-fighting: the eyes differ by 1e-6 m).
    shift = np.array([2 * TILE_M, 0.0, -2 * TILE_M], np.float32)
    moved = r.draw(m.poses[0], m.trans[0] + shift, m.poses[10], m.trans[10] + shift)
    assert (
        _mismatch(moved, _reference(m.poses[0], m.trans[0] + shift, m.betas, m.poses[10], m.trans[10] + shift, size))
        < 0.03
    )
    np.testing.assert_allclose(r.camera.eye - eye_m, shift, atol=1e-4)
    # Another pose draws another picture, and no ghost draws no forecast.
    other = r.draw(m.poses[40], m.trans[40], m.poses[50], m.trans[50])
    assert _mismatch(other, first) > 0.01
    alone = r.draw(m.poses[0], m.trans[0])
    assert _mismatch(alone, first) > 0.001 and alone.shape == first.shape
