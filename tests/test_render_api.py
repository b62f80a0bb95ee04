"""The rendering API end to end on small synthetic motions: silhouettes, orientation, colours,
alignment of predictions, files written, skeleton and SMPL bodies, the CLI."""

from __future__ import annotations

import os

import imageio.v3 as iio
import numpy as np
import pytest

from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.rendering import render_comparison, render_frames, render_skeletons, render_strip

SIZE = 128


def _poses(kind: str) -> np.ndarray:
    """(24, 3) SMPL poses: arms down, or one arm straight up."""
    p = np.zeros((24, 3), np.float32)
    p[16] = [0, 0, -1.3]  # left arm down (rest: along +X)
    p[17] = [0, 0, 1.3]
    if kind == "left_up":
        p[16] = [0, 0, np.pi / 2]  # +X -> +Y
    if kind == "right_up":
        p[17] = [0, 0, -np.pi / 2]  # -X -> +Y
    return p


def _motion(kinds, predicted_from=0, fps=25.0, **kw) -> Motion:
    poses = np.stack([_poses(k) for k in kinds])
    return Motion(poses, np.zeros(10), np.zeros((len(kinds), 3)), fps, predicted_from=predicted_from, **kw)


def _blue(image: np.ndarray) -> np.ndarray:
    """Pixels of the ground truth's (blue) body: the floor and background are near-grey."""
    im = image.astype(int)
    return im[..., 2] - im[..., 0] > 25


def _saturated(image: np.ndarray) -> np.ndarray:
    """Pixels of any coloured (predicted or ground-truth future) body."""
    im = image.astype(int)
    return im.max(-1) - im.min(-1) > 20


@pytest.fixture(scope="module")
def arms():
    return render_frames(_motion(["down", "left_up", "right_up"]), size=SIZE, labels=False)


def test_silhouette_is_plausible_and_follows_the_pose(arms):
    assert arms.shape == (3, SIZE, SIZE, 3) and arms.dtype == np.uint8
    masks = [_blue(f) for f in arms]
    for m in masks:
        assert 0.03 < m.mean() < 0.5
        rows = np.flatnonzero(m.any(1))
        assert rows.max() - rows.min() > 0.5 * SIZE  # a standing person fills most of the height
    inter = (masks[0] & masks[1]).sum()
    union = (masks[0] | masks[1]).sum()
    assert inter / union < 0.9


def test_upright_and_not_mirrored(arms):
    """The subject's raised left hand is the highest point and appears on the image's right
    (the camera looks at the front: SMPL's left side is +X)."""
    for frame, side in ((arms[1], +1), (arms[2], -1)):
        m = _blue(frame)
        ys, xs = np.nonzero(m)
        top = ys.min()
        top_x = xs[ys <= top + 2].mean()
        assert side * (top_x - np.median(xs)) > 3
        # Feet at the bottom: the lowest pixels sit near the body's middle, not at a hand.
        assert abs(xs[ys >= ys.max() - 2].mean() - np.median(xs)) < 0.15 * SIZE


def test_deterministic(arms):
    again = render_frames(_motion(["down", "left_up", "right_up"]), size=SIZE, labels=False)
    assert np.array_equal(arms, again)


def test_antialias_keeps_the_silhouette_and_smooths_its_edge():
    sharp = render_frames(_motion(["left_up"]), size=SIZE, labels=False)[0]
    smooth = render_frames(_motion(["left_up"]), size=SIZE, labels=False, antialias=2)[0]
    hard, soft = _blue(sharp), _blue(smooth)
    assert (hard & soft).sum() / (hard | soft).sum() > 0.85

    # Edge pixels mix body and floor: fewer hard jumps of blueness between neighbouring pixels.
    def jumps(im):
        b = im[..., 2].astype(int) - im[..., 0].astype(int)
        return (np.abs(np.diff(b, axis=1)) > 40).sum() + (np.abs(np.diff(b, axis=0)) > 40).sum()

    assert jumps(smooth) < 0.8 * jumps(sharp)
    with pytest.raises(InputError, match="antialias"):
        render_frames(_motion(["down"]), size=SIZE, antialias=5)


def test_observed_and_predicted_frames_differ_in_colour():
    gt = _motion(["down"] * 4, predicted_from=2)
    frames = render_frames(gt, size=SIZE, labels=False)
    observed, future = _blue(frames[0]).sum(), _blue(frames[3]).sum()
    assert future > 5 * max(observed, 1)
    # Labelled frames carry text (differ from the unlabelled ones only in the corners).
    labelled = render_frames(gt, size=SIZE, frames=[3])
    diff = np.abs(labelled[0].astype(int) - frames[3].astype(int)).sum(-1) > 0
    assert diff.any() and not diff[SIZE // 3 : 2 * SIZE // 3, SIZE // 3 : 2 * SIZE // 3].any()


def test_a_forecast_shown_alone_is_labelled_as_one():
    fc = _motion(["down", "down", "left_up"], predicted_from=2)
    truth = render_frames(fc, size=SIZE, labels=False)[2]
    forecast = render_frames(fc, size=SIZE, labels=False, ground_truth_label="observed + forecast (model)")[2]
    assert _blue(truth).mean() > 0.03 and _blue(forecast).mean() < 0.2 * _blue(truth).mean()  # orange, not blue
    assert _saturated(forecast).mean() > 0.03


def test_predictions_align_and_lay_out():
    gt = _motion(["down", "down", "left_up", "left_up"], predicted_from=2)
    full = _motion(["down", "down", "right_up", "right_up"], predicted_from=2)
    forecast_only = _motion(["right_up", "right_up"], predicted_from=None)
    side = render_frames(gt, {"a": full, "b": forecast_only}, size=SIZE, labels=False)
    assert side.shape == (4, SIZE, 3 * SIZE, 3)
    a, b = side[:, :, SIZE : 2 * SIZE], side[:, :, 2 * SIZE :]
    # Both predictions show the same forecast at the same time (in their own colours), and the
    # observed input before it.
    assert np.array_equal(a[:2], b[:2]) and np.array_equal(a[0], side[0, :, :SIZE])
    for k in (2, 3):
        ma, mb = _saturated(a[k]), _saturated(b[k])
        assert ma.mean() > 0.03 and (ma != mb).sum() < 0.05 * (ma | mb).sum()  # shading differs a little
    assert not np.array_equal(_saturated(a[2]), _blue(side[2, :, :SIZE]))
    overlay = render_frames(gt, {"a": full}, size=SIZE, layout="overlay", labels=False)
    assert overlay.shape == (4, SIZE, SIZE, 3)
    with pytest.raises(InputError, match="fps"):
        render_frames(gt, {"a": full.replace(fps=30.0)}, size=SIZE)
    with pytest.raises(InputError, match="forecast"):
        render_frames(gt.replace(predicted_from=None), {"b": forecast_only}, size=SIZE)
    with pytest.raises(InputError):
        render_frames(gt, size=31)
    with pytest.raises(InputError, match="body"):
        render_frames(gt, size=SIZE, body="robot")


def test_files_gif_mp4_and_strip(tmp_path):
    gt = _motion(["down", "left_up"] * 5 + ["right_up"] * 2, predicted_from=2)
    zero = gt.replace(poses=np.repeat(gt.poses[1:2], gt.num_frames, 0))
    gif = render_comparison(gt, {"zero": zero}, tmp_path / "c.gif", size=64, progress=False)
    frames = iio.imread(gif, index=None)
    assert frames.shape[:3] == (12, 64, 128)
    mp4 = render_comparison(gt, {"zero": zero}, tmp_path / "c.mp4", size=64, progress=False)
    video = iio.imread(mp4, index=None, plugin="pyav") if _has_pyav() else _ffmpeg_frames(mp4)
    assert len(video) == 12 and video[0].shape[:2] == (64, 128)
    strip = render_strip(gt, {"zero": zero}, tmp_path / "s.png", size=64, progress=False)
    image = iio.imread(strip)
    # Offsets 2, 4, 8, 10 fall inside 12 frames after one observed frame... (last observed = 1).
    assert image.shape[1] == 4 * 48 and image.shape[0] > 2 * 64
    assert sorted(os.listdir(tmp_path)) == ["c.gif", "c.mp4", "s.png"]  # no temporary files left
    with pytest.raises(InputError):
        render_comparison(gt, None, tmp_path / "c.avi")
    with pytest.raises(InputError, match="observed"):  # everything predicted: no last observed frame to count from
        render_strip(gt.replace(predicted_from=0), None, tmp_path / "t.png")


def test_strip_of_a_motion_without_predictions_spreads_its_frames(tmp_path):
    """No observed/predicted split: 8 columns, frames 0 .. T-1 evenly spaced, every one observed-grey."""
    gt = _motion(["down", "left_up"] * 10, predicted_from=None)
    image = iio.imread(render_strip(gt, None, tmp_path / "s.png", size=64, progress=False))
    assert image.shape[1] == 8 * 48
    short = iio.imread(render_strip(gt.slice(0, 3), None, tmp_path / "short.png", size=64, progress=False))
    assert short.shape[1] == 3 * 48  # no frame twice
    assert not _saturated(image[30:, 48:]).any()  # no predicted (coloured) body; past the first cell's label
    joints = np.zeros((20, 3, 3))
    joints[:, 1, 1], joints[:, 2, 0] = 0.5, 0.2
    png = render_skeletons(joints, None, (-1, 0, 0), tmp_path / "k.png", fps=25.0, size=64, progress=False)
    assert iio.imread(png).shape[1] == 8 * 48


def _has_pyav() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def _ffmpeg_frames(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def test_gif_rate_is_capped_at_50_fps(tmp_path):
    gt = _motion(["down", "left_up"] * 6, predicted_from=0, fps=120.0)
    gif = render_comparison(gt, None, tmp_path / "fast.gif", size=64, progress=False)
    assert len(iio.imread(gif, index=None)) == 4  # every third frame: 40 fps
    # 25 ms is no whole number of GIF's 10 ms units: delays alternate to keep the total exact.
    from PIL import Image

    with Image.open(gif) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    assert sum(delays) == 100 and set(delays) <= {20, 30}


def test_skeletons_of_other_rigs():
    from shapecast.body.skeletons import cmu_skeleton, h36m_skeleton

    for skel in (h36m_skeleton(), cmu_skeleton()):
        rest = skel.rest_positions_m()
        rest = rest - [0, rest[:, 1].min(), 0]
        moved = rest.copy()
        moved[:, 0] += 0.02 * np.arange(len(rest))  # a shear: not the rest pose
        frames = render_skeletons(
            np.stack([rest, moved]),
            {},
            skel.parents,
            None,
            fps=25,
            predicted_from=0,
            size=SIZE,
            labels=False,
            progress=False,
        )
        assert frames.shape == (2, SIZE, SIZE, 3)
        m = _blue(frames[0])
        assert 0.005 < m.mean() < 0.3
        rows = np.flatnonzero(m.any(1))
        assert rows.max() - rows.min() > 0.5 * SIZE
        assert not np.array_equal(frames[0], frames[1])
    gt = _motion(["down", "left_up"], predicted_from=0)
    skeleton_frames = render_frames(gt, size=SIZE, body="skeleton", labels=False)
    assert 0.005 < _blue(skeleton_frames[0]).mean() < _blue(render_frames(gt, size=SIZE, labels=False)[0]).mean()
    with pytest.raises(InputError):
        render_skeletons(np.zeros((2, 5, 3)), {}, skel.parents, None, fps=25)


def test_skeleton_facing_from_named_hips():
    """A skeleton whose hips say it faces +X is seen from the front: its left side (-Z when facing
    +X) is on the image's right, so a raised left hand is right of the body's middle."""
    from shapecast.rendering.render import hips_of

    names = ("hips", "LeftUpLeg", "LeftFoot", "RightUpLeg", "RightFoot", "Spine", "Head", "LeftHand", "RightHand")
    parents = (-1, 0, 1, 0, 3, 0, 5, 5, 5)
    assert hips_of(names) == (1, 3)
    # Facing +X: left is -Z. Left hand raised above the head.
    pose = np.array(
        [
            [0, 0.9, 0],
            [0, 0.9, -0.1],
            [0, 0.0, -0.1],
            [0, 0.9, 0.1],
            [0, 0.0, 0.1],
            [0, 1.4, 0],
            [0, 1.7, 0],
            [0, 2.0, -0.25],
            [0, 1.0, 0.25],
        ],
        np.float32,
    )
    frames = render_skeletons(
        pose[None],
        {},
        parents,
        None,
        fps=25,
        predicted_from=0,
        hips=hips_of(names),
        size=SIZE,
        labels=False,
        progress=False,
    )
    ys, xs = np.nonzero(_blue(frames[0]))
    assert xs[ys <= ys.min() + 2].mean() > np.median(xs) + 2


def test_smpl_body_renders_from_a_synthetic_model(tmp_path):
    from test_render_body import _smpl_like_model

    path, _ = _smpl_like_model(tmp_path)
    frames = render_frames(_motion(["down", "left_up"]), size=SIZE, body="smpl", smpl_model=path, labels=False)
    m = [_blue(f) for f in frames]
    assert all(0.02 < x.mean() < 0.6 for x in m)
    assert (m[0] != m[1]).sum() > 10


def test_cli_render(tmp_path):
    from shapecast.cli.main import main

    gt = _motion(["down", "left_up", "right_up", "down"], predicted_from=2)
    gt.save(tmp_path / "gt.npz")
    gt.replace(poses=np.repeat(gt.poses[1:2], 4, 0)).save(tmp_path / "pred.npz")
    with pytest.raises(SystemExit) as e:
        main(
            [
                "render",
                str(tmp_path / "gt.npz"),
                "-c",
                f"zero={tmp_path / 'pred.npz'}",
                "-o",
                str(tmp_path / "o.gif"),
                "--size",
                "64",
            ]
        )
    assert e.value.code == 0
    assert iio.imread(tmp_path / "o.gif", index=None).shape[:3] == (4, 64, 128)
    (tmp_path / "bad.npz").write_bytes(b"garbage")
    with pytest.raises(SystemExit) as e:
        main(["render", str(tmp_path / "bad.npz"), "-o", str(tmp_path / "x.gif")])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(
            [
                "render",
                str(tmp_path / "gt.npz"),
                "-o",
                str(tmp_path / "x.gif"),
                "--body",
                "smpl",
                "--smpl-model",
                str(tmp_path / "missing"),
            ]
        )
    assert e.value.code == 2


def test_cli_render_of_a_long_forecast_shows_its_last_observed_second_then_the_forecast(tmp_path, run_cli):
    """80 observed frames at 25 fps + 6 predicted: 25 + 6 frames by default, all 86 with ':'."""
    forecast = _motion(["down", "left_up", "right_up", "down"] * 21 + ["down", "left_up"], predicted_from=80)
    forecast.save(tmp_path / "f.npz")
    for extra, frames in (([], 31), (["--frames", ":"], 86), (["--frames", "70:"], 16), (["--observed", "10"], 86)):
        code, out = run_cli(["render", tmp_path / "f.npz", "-o", tmp_path / "f.gif", "--size", "64", *extra])
        assert code == 0, out
        assert iio.imread(tmp_path / "f.gif", index=None).shape[0] == frames, extra


def test_sampled_futures_of_a_long_input_start_at_its_last_observed_second():
    from shapecast.rendering import render_samples

    futures = [_motion(["down"] * 80 + [k] * 6, predicted_from=80) for k in ("left_up", "right_up")]
    assert render_samples(futures, None, size=64, progress=False).shape[0] == 25 + 6
    assert render_samples(futures, None, size=64, frames=slice(None), progress=False).shape[0] == 86


def test_cli_renders_a_converted_motion_as_a_strip_and_names_the_file_given(tmp_path, run_cli):
    """A plain motion (no predictions) whose source is another file: a strip of spread frames; an
    error names the file on the command line, not the recorded source."""
    motion = _motion(["down", "left_up", "right_up", "down"] * 4, predicted_from=None, source="/elsewhere/take.bvh")
    motion.save(tmp_path / "m.npz")
    code, out = run_cli(["render", tmp_path / "m.npz", "-o", tmp_path / "m.png", "--size", "64"])
    assert code == 0, out
    assert iio.imread(tmp_path / "m.png").shape[1] == 8 * 48
    code, out = run_cli(["render", tmp_path / "m.npz", "-o", tmp_path / "x.png", "--observed", "0"])
    assert code == 2 and "m.npz" in out and "take.bvh" not in out, out


def test_cli_renders_a_cmu_text_motion_as_a_skeleton(tmp_path):
    from fixtures_data import write_text_table

    from shapecast.cli.main import main

    src = tmp_path / "test" / "walking" / "walking_1.txt"
    write_text_table(src, frames=12, width=117)
    with pytest.raises(SystemExit) as e:
        main(["render", str(src), "-o", str(tmp_path / "s.gif"), "--size", "64", "--observed", "6"])
    assert e.value.code == 0
    frames = iio.imread(tmp_path / "s.gif", index=None)
    assert frames.shape[1:3] == (64, 64) and len(frames) >= 4  # 120 Hz -> at most 50 fps in a GIF
    with pytest.raises(SystemExit) as e:
        main(["render", str(src), "-o", str(tmp_path / "s.png"), "--size", "64", "--observed", "3"])
    assert e.value.code == 0 and (tmp_path / "s.png").exists()
    with pytest.raises(SystemExit) as e:
        main(["render", str(src), "-o", str(tmp_path / "x.gif"), "--body", "smpl"])
    assert e.value.code == 2


def test_frames_one_at_a_time_are_the_frames_at_once():
    """``iter_motion_frames`` (for a writer that streams them) draws what ``render_frames`` returns."""
    from shapecast.rendering import iter_motion_frames

    kinds = ["down", "left_up", "right_up", "down"] * 3
    gt = _motion(kinds, predicted_from=6)
    pred = _motion(kinds[::-1], predicted_from=6)
    stream = list(iter_motion_frames(gt, {"model": pred}, size=64, progress=False))
    batch = render_frames(gt, {"model": pred}, size=64)
    assert len(stream) == len(batch) == 12 and np.array_equal(np.stack(stream), batch)
