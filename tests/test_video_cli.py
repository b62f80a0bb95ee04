"""``shapecast video`` end to end on tiny clips: a rendered mannequin, an empty scene, broken files."""

from __future__ import annotations

import numpy as np
import pytest

from shapecast.cli.main import main
from shapecast.data.motion import Motion

pytest.importorskip("mediapipe")
imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")

FPS = 25.0
FRAMES = 12
SIZE = 256


def _write_mp4(path, frames, fps=FPS):
    h, w = frames.shape[1:3]
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, macro_block_size=1, ffmpeg_log_level="error")
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()


def _walk(t: int) -> Motion:
    s = np.arange(t) / FPS
    p = np.zeros((t, 24, 3), np.float32)
    p[:, 1, 0] = -0.5 * np.sin(2 * np.pi * s)
    p[:, 2, 0] = 0.5 * np.sin(2 * np.pi * s)
    p[:, 4, 0] = 0.3 + 0.3 * np.sin(2 * np.pi * s)
    p[:, 16, 2] = -1.1
    p[:, 17, 2] = 1.1
    p[:, 18, 1] = -0.8
    return Motion(poses=p, fps=FPS)


@pytest.fixture(scope="module")
def mannequin_clip(tmp_path_factory):
    from shapecast.rendering import render_frames

    frames = render_frames(_walk(FRAMES), None, size=SIZE, body="mannequin", labels=False)
    path = tmp_path_factory.mktemp("clip") / "mannequin.mp4"
    _write_mp4(path, frames)
    return path


def _run(args) -> int:
    try:
        main(args)
    except SystemExit as e:
        return 0 if e.code is None else e.code
    return 0


def _count_frames(path) -> int:
    return imageio_ffmpeg.count_frames_and_secs(str(path))[0]


def test_video_command_on_a_rendered_mannequin(mannequin_clip, tmp_path, capsys):
    out = tmp_path / "out.mp4"
    assert (
        _run(["video", str(mannequin_clip), "-o", str(out), "--seconds", "0.4", "--iterations", "40", "--sliding"]) == 0
    )
    npz = np.load(out.with_suffix(".npz"))
    assert npz["poses"].shape == (FRAMES, 72) and npz["trans"].shape == (FRAMES, 3) and npz["betas"].shape == (10,)
    assert float(npz["mocap_framerate"]) == FPS
    assert npz["detected"].dtype == bool and npz["detected"].shape == (FRAMES,) and npz["detected"].mean() >= 0.9
    assert npz["confidence"].shape == (FRAMES,) and (npz["confidence"][npz["detected"]] > 0.3).all()
    pred_fps = float(npz["pred_fps"])
    assert npz["pred_poses"].shape == (round(0.4 * pred_fps), 24, 3)
    assert npz["sliding_pred_poses"].shape[1:] == npz["pred_poses"].shape and len(npz["sliding_from"]) > 0
    # The fitted person stands upright in the Y-up world: head above the pelvis above the ankles.
    motion = Motion.load(out.with_suffix(".npz"))
    from shapecast.body.smpl import smpl_joints_m

    j = smpl_joints_m(motion.poses, motion.betas, motion.trans).numpy()
    assert (j[:, 15, 1] > j[:, 0, 1] + 0.3).all() and (j[:, 0, 1] > j[:, 7, 1] + 0.5).all()
    # The video: input frames then the predicted continuation at the input's frame rate.
    assert _count_frames(out) == FRAMES + round(0.4 * FPS)
    assert "body fitted on" in capsys.readouterr().err


def test_video_without_a_person_exits_2_with_one_line(tmp_path, capsys):
    rng = np.random.default_rng(0)
    frames = np.repeat(rng.integers(90, 110, size=(1, 96, 96, 3), dtype=np.uint8), 6, axis=0)
    clip = tmp_path / "empty.mp4"
    _write_mp4(clip, frames)
    out = tmp_path / "out.mp4"
    assert _run(["video", str(clip), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no person found" in err[0] and "empty.mp4" in err[0]
    assert not out.exists() and not out.with_suffix(".npz").exists()


@pytest.mark.parametrize("content", [b"", b"not a video at all\n", None])
def test_corrupt_video_exits_2(tmp_path, capsys, content, mannequin_clip):
    clip = tmp_path / "broken.mp4"
    clip.write_bytes(mannequin_clip.read_bytes()[:2000] if content is None else content)
    assert _run(["video", str(clip), "-o", str(tmp_path / "o.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "broken.mp4" in err[0] and "Traceback" not in err[0]


def test_bad_arguments_exit_2(tmp_path, capsys, mannequin_clip):
    for args in (["-o", str(tmp_path / "o.gif")], ["-o", str(tmp_path / "o.mp4"), "--seconds", "0"]):
        assert _run(["video", str(mannequin_clip), *args]) == 2
    capsys.readouterr()
    assert _run(["video", str(tmp_path / "missing.mp4"), "-o", str(tmp_path / "o.mp4")]) == 2
    assert "missing.mp4" in capsys.readouterr().err
