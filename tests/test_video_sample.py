"""The bundled video sample (``sample_data/video_smpl.h5``): its contract, a rebuild from the real
video in ../shared, the command's bad input, and the demo's table on it."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from shapecast.body.pose_prior import BUNDLED_POSE_PRIOR
from shapecast.body.smpl import smpl_joints_m
from shapecast.data.store import Store
from shapecast.sample_data import VIDEO_SMPL

VIDEOS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "video"
CLIPS = ("pose_1", "pose_squats")


def test_bundled_video_store_contract():
    with Store(VIDEO_SMPL) as s:
        assert (s.kind, s.representation, s.fps) == ("video", "smpl72", 25.0)
        assert s.sequence_names("test") == [f"test.{c}" for c in CLIPS]
        assert list(s.splits) == ["test"]  # every clip is outside the training data
        assert list(s.actions) == list(CLIPS)
        assert "Apache License" in s.acknowledgement and "tfjs-models" in s.acknowledgement
        root = dict(h5py.File(VIDEO_SMPL, "r").attrs)
        assert "Apache License" in root["licence_text"]
        assert json.loads(root["video_config"])["seed"] == 0
        for clip in CLIPS:
            name = f"test.{clip}"
            x, trans, betas, a = s.features(name), s.trans(name), s.betas(name), s.attrs(name)
            assert x.shape[1] == 72 and x.shape[0] >= 75, x.shape  # one 50 + 25-frame window of the demo
            assert np.isfinite(x).all() and np.isfinite(trans).all() and np.isfinite(betas).all()
            assert (a["source_group"], a["source"], a["action"]) == ("video", f"{clip}.mp4", clip)
            assert (
                a["fitted_frames"] <= a["video_frames"] and a["segment_stop"] - a["segment_start"] <= a["fitted_frames"]
            )
        # 30 fps -> 25: 4 s of dance; 5 fps -> 25: 13 s of squats, four frames in five interpolated.
        assert s.attrs("test.pose_1")["source_fps"] == 30.0 and s.num_frames("test.pose_1") == 100
        assert s.attrs("test.pose_squats")["source_fps"] == 5.0 and s.num_frames("test.pose_squats") == 321


@pytest.mark.skipif(not (VIDEOS / "pose_1.mp4").is_file(), reason="../shared videos not present")
def test_rebuild_of_pose_1_equals_the_bundled_arrays(tmp_path):
    pytest.importorskip("mediapipe")
    from shapecast.tasks.video.sample import build_video_sample

    with Store(VIDEO_SMPL) as s:
        stored_prior = h5py.File(VIDEO_SMPL, "r").attrs["pose_prior_sha256"]
        want = {k: getattr(s, k)("test.pose_1") for k in ("features", "trans", "betas")}
    assert hashlib.sha256(BUNDLED_POSE_PRIOR.read_bytes()).hexdigest() == stored_prior, (
        "pose prior refitted: rebuild the video sample (make sample-data)"
    )
    out = build_video_sample([VIDEOS / "pose_1.mp4"], tmp_path / "v.h5", progress=False)
    with Store(out["output"]) as s:
        got = {k: getattr(s, k)("test.pose_1") for k in want}
    # Bit-identical on the machine that built it, with 1 and 2 torch threads. On another CPU
    # (an AVX2 EPYC against the AVX-512 Xeon that built it) MediaPipe's landmarks differ in their
    # last bits, and the fit, warm-started frame to frame, carries that on: median 0.5 mm, mean
    # 1.5 mm, p95 5 mm, and a few frames where an ill-seen knee turns 10-36 degrees. So the bounds
    # are those of a rebuild, an order below the fit's own error (46 mm, docs/video.md), and
    # far below what a changed fit setting moves.
    joints = [
        smpl_joints_m(
            torch.as_tensor(x["features"]).reshape(1, -1, 24, 3),
            torch.as_tensor(x["betas"])[None],
            torch.as_tensor(x["trans"])[None],
        )[0].numpy()
        for x in (got, want)
    ]
    relative_mm = 1000 * np.linalg.norm((joints[0] - joints[0][:, :1]) - (joints[1] - joints[1][:, :1]), axis=-1)
    assert np.median(relative_mm) < 2.0 and relative_mm.mean() < 5.0 and np.percentile(relative_mm, 95) < 20.0
    assert np.median(np.linalg.norm(got["trans"] - want["trans"], axis=-1)) < 0.005
    np.testing.assert_allclose(got["betas"], want["betas"], atol=0.01)


def test_empty_or_missing_video_folder_is_one_line_exit_2(tmp_path, run_cli):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("not a video\n")
    for folder, message in ((empty, "no video files"), (tmp_path / "missing", "video folder not found")):
        code, output = run_cli(["build-video-sample", "--videos", folder, "-o", tmp_path / "out.h5", "-q"])
        lines = output.strip().splitlines()
        assert code == 2 and len(lines) == 1 and message in output and str(folder) in output, output
    assert not (tmp_path / "out.h5").exists()


@pytest.mark.slow
def test_demo_prints_the_table_outside_the_training_data(tmp_path, run_cli):
    code, output = run_cli(["demo", "--out", tmp_path])
    assert code == 0, output
    outside = output[output.index("Outside the training data") :]
    assert "video_smpl.h5" in outside and "average over 2 actions" in outside
    assert "dct_mlp" in outside and "zero_velocity" in outside
    assert (tmp_path / "outside" / "report.md").is_file()
    assert sorted(p.name for p in (tmp_path / "outside" / "samples").glob("*.gif")) == [
        "pose_1_0.gif",
        "pose_squats_0.gif",
    ]
