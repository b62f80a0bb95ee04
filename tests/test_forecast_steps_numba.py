"""The twins ``forecast/steps.py`` (``ForecastSteps``, torch) and ``forecast/steps_numba.py`` (its
compiled kernels, the streaming forecast's fast path) on real and perturbed motion: the window's
canonical poses and network input (``observe``), the range check (``range_weight``) and the forecast
(``finish``); the push's slerp (``forecast.stream``) against ``geometry.rotations.rotvec_slerp``; and
the kernels compiled when a Forecaster is made, not at its first forecast. tests/test_live.py holds
the whole fast path equal to ``Predictor.predict`` on streams (restarts, padding, flagged windows)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from shapecast import Forecaster, Motion
from shapecast.data.store import Store
from shapecast.forecast import steps_numba, stream
from shapecast.forecast.predictor import Predictor, bundled_checkpoint
from shapecast.forecast.steps import RANGE_NLL_THRESHOLD
from shapecast.geometry.rotations import rotvec_slerp
from shapecast.sample_data import CMU_SMPL


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.load(bundled_checkpoint("dct_mlp"), device="cpu")


@pytest.fixture(scope="module")
def walk() -> Motion:
    with Store(CMU_SMPL) as store:
        name = next(n for n in store.sequence_names("test") if store.num_frames(n) >= 150)
        return store.motion(name).slice(0, 150)


# Poses in range, noisy ones on the zero-velocity ramp, and joints 1-21 shuffled (far out of range).
@pytest.mark.parametrize("change, weight", [("none", (0.0, 0.0)), ("noise", (0.05, 0.5)), ("shuffle", (1.0, 1.0))])
def test_the_window_kernels_equal_forecast_steps(predictor, walk, change, weight):
    poses = walk.poses.copy()
    if change == "noise":
        poses[:, 1:22] += np.random.default_rng(0).normal(0, 0.35, poses[:, 1:22].shape).astype(np.float32)
    elif change == "shuffle":
        poses[:, 1:22] = poses[:, [*range(2, 22), 1]]
    f = Forecaster(predictor, input_fps=walk.fps)
    for i in range(80):
        f.push(poses[i], trans=walk.trans[i])
    win = f.window()
    out = f._fast_forecast(win, 25, None)
    fast = predictor.last_range_check  # the fast path's own (a flagged window falls back to predict_features)
    canon, norm, _ = predictor.steps.observe(torch.from_numpy(win[:, :72].copy())[None])
    np.testing.assert_allclose(f._fast.canon, canon[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(f._fast.norm, norm[0].numpy(), atol=1e-5)
    nll, w = predictor.steps.range_weight(canon)
    np.testing.assert_allclose(fast.median_nll, nll.numpy(), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(fast.weight, w.numpy(), atol=1e-6)
    assert weight[0] <= fast.weight[0] <= weight[1]
    flagged = bool(nll[0] > RANGE_NLL_THRESHOLD)
    assert fast.flagged.tolist() == [flagged] and (out is None) == flagged == (change != "none")
    if out is not None:  # ForecastSteps.finish: yaw back, onto the input's own form, held columns
        np.testing.assert_allclose(out, predictor.predict_features(win[:, :72].copy(), 25), atol=1e-5)


@pytest.mark.parametrize("representation", ["smpl72", "cmu117"])
def test_the_push_slerp_equals_geometrys(representation):
    p = Predictor.from_model("zero_velocity", representation=representation, fps=25.0, past_frames=2)
    f = Forecaster(p, input_fps=30.0)
    rot = np.array(p.rep.rotation_dims)
    width = f._buf.shape[1]
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, width)).astype(np.float32)
    for x, seed in ((a, 2), (b, 3)):
        x[rot] = Rotation.random(len(rot) // 3, random_state=seed).as_rotvec().reshape(-1)
    b[rot[:3]] = a[rot[:3]]  # one joint that stays put
    other = np.setdiff1d(np.arange(width), rot)
    for w in (0.0, 0.3, 0.999, 1.0):
        out = f._between(a, b, w)
        assert out.dtype == np.float32
        ra, rb = (torch.from_numpy(x[rot].astype(np.float64).reshape(-1, 3)) for x in (a, b))
        ref = rotvec_slerp(ra, rb, torch.full((len(ra),), w, dtype=torch.float64)).reshape(-1).numpy()
        np.testing.assert_allclose(out[rot], ref, atol=1e-6)
        np.testing.assert_allclose(out[other], (1 - w) * a[other] + w * b[other], atol=1e-6)


def test_the_kernels_are_compiled_when_the_forecaster_is_made(predictor, walk):
    kernels = (
        steps_numba._frame_terms,
        steps_numba._observe,
        steps_numba._median_nll,
        steps_numba._finish,
        stream._between,
    )
    f = Forecaster(predictor, input_fps=30.0)
    compiled = [len(k.signatures) for k in kernels]
    assert all(compiled)
    for i in range(70):  # 30 fps into the 25 fps model: slerped frames
        f.push(walk.poses[i], trans=walk.trans[i])
    f.forecast(25)
    assert [len(k.signatures) for k in kernels] == compiled  # the first push and forecast compiled nothing
