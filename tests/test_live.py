"""Live forecasting: the streaming Forecaster against Predictor.predict, the causal fit, the frame
source under a slow consumer, and ``shapecast live`` ending cleanly however its source ends."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from bundled_models import without_the_floor
from fixtures_video import hip_centred, synthetic_clip
from scipy.spatial.transform import Rotation, Slerp

from shapecast import Forecaster, Motion
from shapecast.data.motion import SkeletonMotion
from shapecast.data.store import Store
from shapecast.errors import InputError
from shapecast.forecast.predictor import Predictor, bundled_checkpoint
from shapecast.sample_data import CMU_SMPL
from shapecast.video.causal_fit import CausalFitConfig, fit_landmarks_causal, frame_of
from shapecast.video.landmarks import Landmarks
from shapecast.video.live_source import FrameSource

ATOL = 1e-5


@pytest.fixture(scope="module")
def walk() -> Motion:
    with Store(CMU_SMPL) as store:
        name = next(n for n in store.sequence_names("test") if store.num_frames(n) >= 150)
        return store.motion(name).slice(0, 150)


@pytest.fixture(scope="module", params=["dct_mlp", "martinez", "dct_mlp without the floor"])
def predictor(request) -> Predictor:
    if request.param.endswith("without the floor"):
        return without_the_floor(request.param.split()[0])
    return Predictor.load(bundled_checkpoint(request.param), device="cpu")


def _stream(forecaster: Forecaster, motion: Motion, times=None, frames=None) -> None:
    for i in range(motion.num_frames) if frames is None else frames:
        forecaster.push(
            motion.poses[i], t_s=None if times is None else times[i], trans=motion.trans[i], betas=motion.betas
        )


def _assert_same_forecast(out: Motion, ref: Motion) -> None:
    np.testing.assert_allclose(out.poses[out.predicted_from :], ref.poses[ref.predicted_from :], atol=ATOL)
    np.testing.assert_allclose(out.trans[out.predicted_from :], ref.trans[ref.predicted_from :], atol=ATOL)
    # The past it returns is the end of the batch's (resampled) past.
    np.testing.assert_allclose(
        out.poses[: out.predicted_from], ref.poses[: ref.predicted_from][-out.predicted_from :], atol=ATOL
    )


def test_streaming_equals_batch_on_the_same_past(predictor, walk):
    f = Forecaster(predictor, input_fps=walk.fps)
    assert (
        predictor.canonical_smpl and predictor.range_check and predictor.hold_dims
    )  # the checks batch applies, applied here too
    for stop in (60, 100, 150):
        _stream(f, walk, frames=range(f.pushed, stop))
        _assert_same_forecast(f.forecast(25), predictor.predict(walk.slice(0, stop), 25))
    assert f.buffered == f.capacity == predictor.past_frames


def _slerp_motion(motion: Motion, times_s: np.ndarray, fps: float, src_t: np.ndarray | None = None) -> Motion:
    """The motion (its frames at ``src_t``, default i / fps) sampled at ``times_s``: scipy's Slerp
    per joint, trans by np.interp; an independent reference for the Forecaster's resampling."""
    src_t = np.arange(motion.num_frames) / motion.fps if src_t is None else src_t
    poses = np.stack(
        [
            Slerp(src_t, Rotation.from_rotvec(motion.poses[:, j].astype(np.float64)))(times_s).as_rotvec()
            for j in range(24)
        ],
        axis=1,
    )
    trans = np.stack([np.interp(times_s, src_t, motion.trans[:, k]) for k in range(3)], axis=1)
    return Motion(poses=poses, trans=trans, betas=motion.betas, fps=fps)


@pytest.mark.parametrize("input_fps", [50.0, 30.0])
def test_frame_rate_conversion_matches_predict_on_the_resampled_motion(predictor, walk, input_fps):
    # A stream at input_fps (the 25 fps clip slerped onto its grid), fed to a 25 fps model.
    n = int(np.floor((walk.num_frames - 1) * input_fps / walk.fps)) + 1
    stream = _slerp_motion(walk, np.arange(n) / input_fps, input_fps)
    f = Forecaster(predictor, input_fps=input_fps)
    _stream(f, stream)
    # Reference: the stream at the model's frame rate, by scipy (50 -> 25 keeps every other frame).
    m = int(np.floor((n - 1) * predictor.fps / input_fps + 1e-9)) + 1
    reference = _slerp_motion(stream, np.arange(m) / predictor.fps, predictor.fps)
    if input_fps == 50.0:
        np.testing.assert_allclose(reference.poses, stream.poses[::2], atol=1e-5)
    _assert_same_forecast(f.forecast(10), predictor.predict(reference, 10))
    assert f.latest_time_s == pytest.approx((m - 1) / predictor.fps)


def test_a_short_gap_is_bridged_a_long_gap_restarts(predictor, walk):
    f = Forecaster(predictor, input_fps=walk.fps, max_gap_s=0.5)
    kept = [i for i in range(walk.num_frames) if not 90 <= i < 96]  # 0.28 s without frames
    _stream(f, walk, frames=kept)
    assert f.resets == 0
    # Reference: the gap filled by scipy's slerp between frames 89 and 96 (constant angular velocity).
    inner = np.array(kept)
    gapped = Motion(poses=walk.poses[inner], trans=walk.trans[inner], betas=walk.betas, fps=walk.fps)
    times = np.arange(walk.num_frames) / walk.fps
    reference = _slerp_motion(gapped, times, walk.fps, src_t=inner / walk.fps)
    np.testing.assert_allclose(reference.poses[inner], walk.poses[inner], atol=1e-5)
    _assert_same_forecast(f.forecast(25), predictor.predict(reference, 25))

    # A gap over max_gap_s empties the buffer: the forecast is that of the frames after it.
    g = Forecaster(predictor, max_gap_s=0.5)
    for i in range(20):
        g.push(walk.poses[i], t_s=i / walk.fps, trans=walk.trans[i])
    after = walk.slice(40, 150)
    for i in range(after.num_frames):
        if i == predictor.past_frames - 1:
            with pytest.raises(InputError, match="needs 50 frames"):
                g.forecast(5)
        g.push(after.poses[i], t_s=(40 + i) / walk.fps + 1.0, trans=after.trans[i])
    assert g.resets == 1 and g.buffered == predictor.past_frames
    _assert_same_forecast(g.forecast(25), predictor.predict(after, 25))


def test_the_buffer_and_the_model_input_stay_the_same_size(walk, monkeypatch):
    predictor = Predictor.load(bundled_checkpoint("dct_mlp"), device="cpu")
    f = Forecaster(predictor, input_fps=25.0)
    buffer, terms, prior_terms = f._buf, f._fast.terms, f._fast.prior_terms
    seen = []
    real = predictor.model.forward
    monkeypatch.setattr(
        predictor.model,
        "forward",
        lambda past, frames, action=None: seen.append(tuple(past.shape)) or real(past, frames, action),
    )
    for k in range(1200):  # 48 s of stream
        i = k % walk.num_frames
        f.push(walk.poses[i], trans=walk.trans[i])
        if k in (60, 1199):
            f.forecast(5)
    assert f._buf is buffer and buffer.shape == (2 * f.capacity, 75)
    assert (
        f._fast.terms is terms
        and f._fast.prior_terms is prior_terms
        and len(terms) == len(prior_terms) == 2 * f.capacity
    )  # the per-frame terms too
    assert seen == [(1, f.capacity, 72), (1, f.capacity, 72)]
    assert f.forecast(5) is f.forecast(5) and len(seen) == 2  # no new frame: the forecast is not recomputed


def test_the_per_frame_terms_give_the_exact_paths_numbers(predictor, walk, monkeypatch):
    """The fast path (per-frame terms, compiled) against predict_features (ForecastSteps, torch) on
    the same windows, also right after a restart, padded (fewer frames than the model's past) and
    with the range check flagged (the exact path's blend)."""
    f = Forecaster(predictor, input_fps=walk.fps, max_gap_s=0.1)
    _stream(f, walk, frames=range(0, 70))
    f.forecast(25)
    assert f._fast.done == 70  # terms are made at the forecast, of the frames that came since the last one
    _stream(f, walk, times=np.arange(walk.num_frames) / walk.fps + 5.0, frames=range(70, 130))  # 5 s gap: a new segment
    assert f.resets == 1 and f._fast.done == 0
    out = f.forecast(25)
    assert f._fast.done == 60
    ref = predictor.predict_features(f.window()[:, :72].copy(), 25)
    np.testing.assert_allclose(out.poses[out.predicted_from :].reshape(25, 72), ref, atol=ATOL)
    assert predictor.last_range_check is not None and not predictor.last_range_check.flagged.any()
    padded = Forecaster(predictor, input_fps=walk.fps, pad=True)
    for stop in (1, 2, 37):  # the window repeats the segment's first frame in front
        _stream(padded, walk, frames=range(padded.pushed, stop))
        out = padded.forecast(25)
        win = padded.window()[:, :72]
        ref = predictor.predict_features(np.concatenate([np.repeat(win[:1], predictor.past_frames - stop, 0), win]), 25)
        np.testing.assert_allclose(out.poses[out.predicted_from :].reshape(25, 72), ref, atol=ATOL)
    assert padded._fast.done == 37
    shuffled = walk.poses.copy()
    shuffled[:, 1:22] = shuffled[:, [*range(2, 22), 1]]  # out of the prior's range: flagged, blended
    g = Forecaster(predictor, input_fps=walk.fps)
    for i in range(60):
        g.push(shuffled[i], trans=walk.trans[i])
    with pytest.warns(UserWarning, match="outside the pose prior"):
        out = g.forecast(25)
    with pytest.warns(UserWarning):
        ref = predictor.predict_features(g.window()[:, :72].copy(), 25)
    np.testing.assert_allclose(out.poses[out.predicted_from :].reshape(25, 72), ref, atol=ATOL)


@pytest.mark.parametrize("floor", [False, True])
def test_the_onnx_backend_equals_torch(walk, floor):
    """backend="onnx" (the network alone through onnxruntime, with the physics floor inside it
    where the model has one) against the exact torch backend."""
    predictor = Predictor.load(bundled_checkpoint("dct_mlp"), device="cpu") if floor else without_the_floor("dct_mlp")
    fast, exact = Forecaster(predictor, input_fps=walk.fps, backend="onnx"), Forecaster(predictor, input_fps=walk.fps)
    for f in (fast, exact):
        _stream(f, walk, frames=range(60))
    a, b = fast.forecast(10), exact.forecast(10)
    np.testing.assert_allclose(a.poses, b.poses, atol=1e-4)
    assert fast.network.export_s.keys() == {10}
    with pytest.raises(InputError, match="backend"):
        Forecaster(predictor, backend="tensorrt")


def test_feature_and_joint_position_streams_match_batch():
    for rep in ("cmu117", "h36m_joints66"):
        p = Predictor.from_model("dct_mlp", representation=rep, fps=25.0, past_frames=10, num_blocks=2, output_frames=5)
        rng = np.random.default_rng(0)
        feats = np.cumsum(rng.normal(0, 0.02, (40, p.rep.dim)), axis=0).astype(np.float32)
        motion = SkeletonMotion(features=feats, representation=rep, fps=50.0)
        f = Forecaster(p, input_fps=50.0)
        for row in feats:
            f.push(row.reshape(-1, 3) if p.rep.is_positions else row)
        out, ref = f.forecast(7), p.predict(motion, 7)
        np.testing.assert_allclose(out.features[out.predicted_from :], ref.features[ref.predicted_from :], atol=ATOL)


def test_bad_pushes_raise_input_error(walk):
    f = Forecaster(Predictor.load(bundled_checkpoint("dct_mlp"), device="cpu"))
    with pytest.raises(InputError, match="timestamp"):
        f.push(walk.poses[0])  # no input_fps, no t_s
    f.push(walk.poses[0], t_s=1.0)
    with pytest.raises(InputError, match="increase"):
        f.push(walk.poses[1], t_s=1.0)
    with pytest.raises(InputError, match="SMPL poses"):
        f.push(np.zeros((23, 3)), t_s=2.0)
    with pytest.raises(InputError, match="NaN"):
        f.push(np.full((24, 3), np.nan), t_s=2.0)


# ---------------------------------------------------------------------------------------------
# The causal fit
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def clip():
    return synthetic_clip(40)


def test_causal_fit_uses_past_frames_only_and_tracks_the_body(clip):
    poses, betas, lm, joints = clip
    res = fit_landmarks_causal(lm)
    err_mm = 1000 * np.linalg.norm(hip_centred(res.poses, res.betas)[:, :22] - joints[:, :22], axis=-1).mean()
    assert err_mm < 35, (
        err_mm
    )  # the offline fit's test asks < 30 mm of it after 200 steps over the whole clip; 28.5 measured
    assert abs(res.betas[0] - betas[0]) < 0.35  # height from the bone lengths of the frames seen
    assert res.fitted.all() and (res.segment == 0).all()
    # Changing the future leaves every earlier frame's body as it was.
    later = Landmarks(
        np.where(np.arange(40)[:, None, None] >= 25, lm.world_m[::-1], lm.world_m),
        lm.image_xy,
        lm.visibility,
        lm.detected,
        lm.confidence,
        lm.width,
        lm.height,
        lm.fps,
    )
    torch.manual_seed(1)  # nothing random in the fit either
    changed = fit_landmarks_causal(later)
    np.testing.assert_array_equal(changed.poses[:25], res.poses[:25])
    assert np.abs(changed.poses[25:] - res.poses[25:]).max() > 0.1


def test_causal_fit_holds_over_a_short_gap_and_restarts_after_a_long_one(clip):
    _, _, lm, _ = clip
    gaps = lm.without(np.isin(np.arange(40), [10, 11] + list(range(20, 36))))  # 2 frames, then 16 (> 0.5 s at 30 fps)
    res = fit_landmarks_causal(gaps, CausalFitConfig(steps=4))
    assert not res.fitted[[10, 11]].any() and not res.fitted[20:36].any()
    np.testing.assert_array_equal(res.poses[10], res.poses[9])  # held, not invented
    assert list(np.unique(res.segment[res.fitted])) == [0, 1] and (res.segment[36:] == 1).all()


# ---------------------------------------------------------------------------------------------
# The frame source and the live task
# ---------------------------------------------------------------------------------------------


def _frames(n: int, size: int = 32):
    """Synthetic frames whose first pixel spells their index (the fake detector reads it)."""
    for i in range(n):
        img = np.full((size, size, 3), 90, np.uint8)
        img[0, 0, :2] = divmod(i, 256)
        yield img


def test_the_queue_stays_bounded_when_the_consumer_is_slower():
    src = FrameSource(_frames(60), 32, 32, fps=200.0, realtime=True, queue_size=2)
    taken, longest = [], 0
    with src:
        while (frame := src.get(2.0)) is not None:
            longest = max(longest, len(src._queue) + 1)
            taken.append(frame.index)
            time.sleep(0.02)  # 4 source frames' time per frame
    assert src.end_reason == "source ended after 60 frames"
    assert longest <= 2 and src.read == 60
    assert len(taken) + src.dropped == 60 and src.dropped > 30
    assert taken == sorted(taken) and taken[-1] == 59  # always the newest frames, never a backlog


def test_landmarks_are_found_one_frame_ahead_never_more():
    from shapecast.video.live_detection import DetectAhead

    state = {"calls": 0, "taken": 0, "busy": False, "overlapped": 0, "ahead": 0}

    def detector(image):
        state["calls"] += 1
        state["ahead"] = max(state["ahead"], state["calls"] - state["taken"])
        state["overlapped"] += state["busy"]
        time.sleep(0.01)
        return int(image[0, 0, 0]) * 256 + int(image[0, 0, 1]), None

    src = FrameSource(_frames(12), 32, 32, fps=30.0, realtime=False, queue_size=1000)
    seen = []
    with src:
        ahead = DetectAhead(src, detector, 2.0)
        while (item := ahead.next()) is not None:
            state["taken"] += 1
            state["busy"] = True  # the consumer fits, forecasts and draws this frame
            seen.append((item[0].index, item[1]))
            time.sleep(0.02)
            state["busy"] = False
        ahead.close()
    assert seen == [(i, i) for i in range(12)]  # every frame, in order, with its own landmarks
    assert state["ahead"] == 1  # never a second detection before the consumer took the first
    assert state["overlapped"] >= 6  # the next frame's detection ran while this one was processed (11 at best)


class _FakeDetector:
    """Landmarks of a known synthetic body for the frame whose index the image spells."""

    def __init__(self, lm: Landmarks, interrupt_at: int | None = None, person: bool = True):
        self.lm, self.interrupt_at, self.person, self.calls = lm, interrupt_at, person, 0

    def __call__(self, image):
        self.calls += 1
        if self.interrupt_at is not None and self.calls == self.interrupt_at:
            raise KeyboardInterrupt
        one = frame_of(self.lm, (int(image[0, 0, 0]) * 256 + int(image[0, 0, 1])) % self.lm.num_frames)
        return (one if self.person else one.without(np.ones(1, bool))), None


def _live(tmp_path, frames, detector, **cfg):
    from shapecast.tasks.live import LiveConfig, run_live

    src = FrameSource(frames, 32, 32, fps=30.0, realtime=False, queue_size=1000)
    out = tmp_path / "live.mp4"
    cfg = LiveConfig(seconds=0.4, stall_timeout_s=0.5, fit=CausalFitConfig(steps=2), **cfg)
    return run_live(src, out, cfg, detector=detector), out


def _complete(out, processed: int) -> dict:
    import imageio_ffmpeg

    npz = dict(np.load(out.with_suffix(".npz")))
    assert len(npz["index"]) == processed and npz["forecast_poses"].shape == (processed, 10, 24, 3)
    assert np.isfinite(npz["forecast_poses"][-1]).all() and npz["poses"].shape == (processed, 24, 3)
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == npz["index"][-1] - npz["index"][0] + 1
    assert not list(out.parent.glob(".tmp-*"))
    return npz


@pytest.mark.parametrize("ahead", [False, True])
def test_a_source_that_ends_stalls_or_breaks_leaves_complete_files(tmp_path, clip, ahead):
    lm = clip[2]
    ended, out = _live(tmp_path, _frames(12), _FakeDetector(lm), detect_ahead=ahead)
    assert ended.end_reason == "source ended after 12 frames" and ended.processed == 12
    assert str(_complete(out, 12)["end_reason"]) == ended.end_reason

    release = threading.Event()

    def stalling():
        yield from _frames(6)
        release.wait(10)  # a camera that stops sending

    stalled, out = _live(tmp_path, stalling(), _FakeDetector(lm), detect_ahead=ahead)
    release.set()
    assert stalled.end_reason.startswith("source stalled: no frame for 0.5 s") and stalled.processed == 6
    _complete(out, 6)

    def corrupt():
        yield from _frames(7)
        yield np.zeros((31, 32, 3), np.uint8)

    broken, out = _live(tmp_path, corrupt(), _FakeDetector(lm), detect_ahead=ahead)
    assert broken.end_reason.startswith("frame 7 is corrupt") and broken.processed == 7
    _complete(out, 7)

    interrupted, out = _live(tmp_path, _frames(30), _FakeDetector(lm, interrupt_at=9), detect_ahead=ahead)
    assert interrupted.end_reason == "interrupted (Ctrl-C)" and interrupted.processed == 8
    _complete(out, 8)


def test_a_source_without_a_person_writes_nothing(tmp_path, clip):
    with pytest.raises(InputError, match="no person found in any frame"):
        _live(tmp_path, _frames(5), _FakeDetector(clip[2], person=False))
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("body", ["skeleton", "mannequin"])
def test_the_panel_draws_the_body_and_its_forecast_ghost(body):
    from shapecast.body.smpl import smpl_joints_m
    from shapecast.video.causal_fit import FrameFit
    from shapecast.video.live_panel import LivePanel

    poses = np.zeros((24, 3), np.float32)
    ghost_poses = poses.copy()
    ghost_poses[16, 2], ghost_poses[17, 2] = -1.2, 1.2  # arms down
    trans, ghost_trans = np.array([0.0, 0.0, -3.0], np.float32), np.array([0.4, 0.0, -3.0], np.float32)
    joints = lambda p, t: smpl_joints_m(torch.as_tensor(p[None]), torch.zeros(10), torch.as_tensor(t[None]))[0].numpy()  # noqa: E731
    fit = FrameFit(poses, trans, joints(poses, trans), np.zeros(10, np.float32), True, 0)
    img = LivePanel(body, 96).draw(fit, joints(ghost_poses, ghost_trans), ghost_poses, ghost_trans).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert img.shape == (96, 96, 3)
    assert ((b > r + 40) & (b > g)).sum() > 50  # the fitted body, blue
    assert ((r > b + 40) & (r > g)).sum() > 50  # its forecast, orange


def test_the_live_path_never_imports_roma_or_torch_dynamo():
    """Their import is ~1.3 s of a cold start: the live modules, the skeleton panel's ghost and a
    forecast of the bundled model on the physics floor (its SO(3) steps) do without them (a fresh
    process: this one has imported both)."""
    code = (
        "import sys, numpy as np; import shapecast.tasks.live; from shapecast.video.live_panel import ghost_joints; "
        "from shapecast.forecast.predictor import Predictor, bundled_checkpoint; "
        "from shapecast.forecast.stream import Forecaster; "
        "ghost_joints((np.zeros((1, 24, 3), np.float32), np.zeros((1, 3), np.float32)), np.zeros(10, np.float32)); "
        "f = Forecaster(Predictor.load(bundled_checkpoint('dct_mlp'), device='cpu'), pad=True); "
        "assert f.predictor.model.floor is not None; f.push(np.zeros(f.dim, np.float32), t_s=0.0); f.forecast(10); "
        "print('roma' in sys.modules, 'torch._dynamo' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_prepare_leaves_nothing_for_a_live_start_to_compile(tmp_path):
    """`shapecast prepare` into an empty numba cache; then a live run in a fresh process (a scripted
    detector on synthetic frames) loads every kernel it uses from there: it writes nothing to the
    cache, which any kernel compiled on the way would (an index and its code)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    out = subprocess.run(
        [sys.executable, "-m", "shapecast", "prepare"], env=env, capture_output=True, text=True, check=True
    )
    assert "live kernels compiled and cached in" in out.stderr
    cached = {p: p.stat().st_mtime_ns for p in (tmp_path / "numba").rglob("*")}
    assert any(p.suffix == ".nbc" for p in cached)
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        "from fixtures_video import synthetic_clip; from test_live import _FakeDetector, _frames; "
        "from shapecast.tasks.live import LiveConfig, run_live; from shapecast.video.live_source import FrameSource; "
        "src = FrameSource(_frames(12), 32, 32, fps=30.0, realtime=False, queue_size=1000); "
        f"r = run_live(src, {str(tmp_path / 'live.mp4')!r}, LiveConfig(seconds=0.4), "
        "detector=_FakeDetector(synthetic_clip(20)[2])); print(r.processed)"
    )
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert run.stdout.split()[-1] == "12"
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "numba").rglob("*")} == cached


# ---------------------------------------------------------------------------------------------
# The command, with MediaPipe, on small videos written here
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mannequin_clip(tmp_path_factory):
    pytest.importorskip("mediapipe")
    from test_video_cli import _walk, _write_mp4

    from shapecast.rendering import render_frames

    path = tmp_path_factory.mktemp("live") / "mannequin.mp4"
    _write_mp4(path, render_frames(_walk(20), None, size=256, body="mannequin", labels=False))
    return path


def test_live_command_on_a_rendered_mannequin(mannequin_clip, tmp_path, run_cli):
    out = tmp_path / "out.mp4"
    code, text = run_cli(["live", mannequin_clip, "-o", out, "--seconds", "0.4", "--steps", "3"])
    assert code == 0, text
    lines = [line for line in text.strip().splitlines() if not line.startswith("note:")]
    assert (
        lines[0].startswith("source ended after 20 frames: ") and "dropped" in lines[0] and "latency median" in lines[0]
    )
    npz = np.load(out.with_suffix(".npz"))
    assert int(npz["read"]) == 20 and len(npz["index"]) + int(npz["dropped"]) == 20
    assert npz["detected"].mean() > 0.5 and npz["forecast_poses"].shape[1:] == (10, 24, 3)


def test_live_command_without_a_person_or_with_bad_input_exits_2(tmp_path, run_cli):
    pytest.importorskip("mediapipe")
    from test_video_cli import _write_mp4

    clip = tmp_path / "empty.mp4"
    _write_mp4(clip, np.repeat(np.random.default_rng(0).integers(90, 110, (1, 96, 96, 3), dtype=np.uint8), 6, axis=0))
    out = tmp_path / "out.mp4"
    code, text = run_cli(["live", clip, "-o", out])
    assert code == 2 and len(text.strip().splitlines()) == 1 and "no person found" in text and "empty.mp4" in text
    assert not out.exists() and not out.with_suffix(".npz").exists()
    for args in (
        [clip, "-o", tmp_path / "o.gif"],
        [clip, "-o", out, "--seconds", "0"],
        [tmp_path / "missing.mp4", "-o", out],
    ):
        code, text = run_cli(["live", *args])
        assert code == 2 and len(text.strip().splitlines()) == 1, text
    (tmp_path / "junk.mp4").write_bytes(b"not a video\n")
    code, text = run_cli(["live", tmp_path / "junk.mp4", "-o", out])
    assert code == 2 and "junk.mp4" in text and "Traceback" not in text
