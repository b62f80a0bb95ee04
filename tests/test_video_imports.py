"""Restricted unpickler and the VIBE/PARE, PHALP and WHAM importers, on synthetic files."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation, Slerp

from shapecast.body.smpl import smpl_joints_m
from shapecast.data.formats.video_estimates import CAMERA_TO_WORLD, is_video_estimate, read_video_estimate
from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.safe_pickle import safe_load_pickle, safe_loads

RNG = np.random.default_rng(7)


def _payload():
    rng = np.random.default_rng(0)
    return {
        1: {
            "pose": rng.normal(size=(5, 72)).astype(np.float32),
            "fortran": np.asfortranarray(rng.normal(size=(3, 4))),
            "ids": np.arange(5),
            "name": "x",
            "raw": b"abc",
            "tags": {1, 2},
            "scalar": np.float32(3.5),
            "nested": [1.5, None, (2, 3), {"k": True}],
        }
    }


def _same(a, b):
    assert np.array_equal(a[1]["pose"], b[1]["pose"]) and np.array_equal(a[1]["fortran"], b[1]["fortran"])
    assert a[1]["tags"] == {1, 2} and a[1]["raw"] == b"abc" and a[1]["scalar"] == np.float32(3.5)
    assert a[1]["nested"] == b[1]["nested"] and a[1]["name"] == "x"


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_plain_pickles_round_trip(protocol):
    _same(safe_loads(pickle.dumps(_payload(), protocol=protocol)), _payload())


@pytest.mark.parametrize("compress", [0, 3, ("gzip", 3), ("bz2", 3), ("xz", 3), ("lzma", 3)])
def test_joblib_dumps_read_without_joblib(tmp_path, compress):
    joblib = pytest.importorskip("joblib")
    path = tmp_path / "out.pkl"
    joblib.dump(_payload(), path, compress=compress)
    _same(safe_load_pickle(path), _payload())


class _Smuggler:
    """Unpickling this with pickle.load would create a file: the proof that code ran."""

    def __init__(self, target: Path):
        self.target = target

    def __reduce__(self):
        return (Path.touch, (self.target,))


class _System:
    def __reduce__(self):
        return (os.system, ("echo should-never-run",))


def test_pickle_smuggling_a_callable_is_refused(tmp_path):
    target = tmp_path / "pwned"
    data = pickle.dumps({1: {"pose": np.zeros((2, 72)), "betas": _Smuggler(target)}})
    pickle.loads(data)  # the unrestricted unpickler really runs it ...
    assert target.exists()
    target.unlink()
    with pytest.raises(InputError, match="refusing to load pathlib"):
        safe_loads(data)
    assert not target.exists()  # ... ours did not
    with pytest.raises(InputError, match="refusing"):
        safe_loads(pickle.dumps([_System()]))
    with pytest.raises(InputError, match="refusing"):  # a bare class reference is refused too
        safe_loads(pickle.dumps({"cls": Motion}))


def test_joblib_object_arrays_and_garbage_are_refused(tmp_path):
    joblib = pytest.importorskip("joblib")
    path = tmp_path / "obj.pkl"
    joblib.dump({"a": np.array([{"x": 1}, None], dtype=object)}, path)
    with pytest.raises(InputError, match="object array"):
        safe_load_pickle(path)
    good = pickle.dumps(_payload())
    with pytest.raises(InputError):
        safe_loads(good[: len(good) // 2])
    with pytest.raises(InputError):
        safe_loads(b"\x78garbage that is not zlib")


# --------------------------------------------------------------------------------------------
# Synthetic tool outputs built from a known world motion
# --------------------------------------------------------------------------------------------


def _world_motion(t=12):
    poses = RNG.normal(scale=0.3, size=(t, 24, 3))
    poses[:, 0] = RNG.normal(scale=0.5, size=(t, 3))
    trans = np.cumsum(RNG.normal(scale=0.02, size=(t, 3)), axis=0) + [0.1, 0.9, 3.0]
    betas = RNG.normal(scale=0.5, size=10)
    return poses, trans, betas


def _joints(poses, betas, trans):
    return smpl_joints_m(
        torch.as_tensor(poses, dtype=torch.float64), torch.as_tensor(betas), torch.as_tensor(trans, dtype=torch.float64)
    ).numpy()


def _camera_body(poses, trans, betas):
    """The same body in the camera frame (Y down): the camera joints are the world's flipped."""
    from shapecast.data.formats.video_estimates import camera_to_world

    return camera_to_world(poses, trans, betas)  # the flip is its own inverse


def test_camera_to_world_matches_flipping_the_joints():
    poses, trans, betas = _world_motion()
    cam_poses, cam_trans = _camera_body(poses, trans, betas)
    # Independent of the J0 algebra: joints of the camera-frame body are the world joints flipped.
    np.testing.assert_allclose(
        _joints(cam_poses, betas, cam_trans), _joints(poses, betas, trans) @ CAMERA_TO_WORLD.T, atol=1e-5
    )


def test_vibe_pkl_longest_track_and_gap_filling(tmp_path):
    poses, trans, betas = _world_motion(12)
    cam_poses, _ = _camera_body(poses, np.zeros_like(trans), betas)
    keep = np.array([0, 1, 2, 3, 6, 7, 8, 9, 10, 11])  # frames 4 and 5 missing from the track
    data = {
        1: {"pose": cam_poses[:3].reshape(3, 72), "betas": np.tile(betas, (3, 1)), "frame_ids": np.arange(3)},
        2: {
            "pose": cam_poses[keep].reshape(-1, 72),
            "betas": np.tile(betas, (len(keep), 1)) + RNG.normal(scale=1e-3, size=(len(keep), 10)),
            "frame_ids": keep + 100,
            "orig_cam": np.ones((len(keep), 4)),
            "joints3d": np.zeros((len(keep), 49, 3)),
        },
    }
    path = tmp_path / "vibe_output.pkl"
    path.write_bytes(pickle.dumps(data))
    assert is_video_estimate(path)
    m = read_video_estimate(path, fps=25.0)
    assert m.num_frames == 12 and m.fps == 25.0 and "track 2" in m.action
    np.testing.assert_allclose(m.betas, betas, atol=5e-3)
    rot = Rotation.from_rotvec(m.poses.reshape(-1, 3).astype(np.float64)).as_matrix().reshape(12, 24, 3, 3)
    true = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(12, 24, 3, 3)
    np.testing.assert_allclose(rot[keep], true[keep], atol=2e-5)
    # Missing frames: scipy's Slerp between frames 3 and 6, per joint.
    for j in (0, 5, 17):
        ref = Slerp([3, 6], Rotation.from_rotvec(poses[[3, 6], j]))([4, 5]).as_matrix()
        np.testing.assert_allclose(rot[[4, 5], j], ref, atol=2e-5)
    assert read_video_estimate(path, track=1).num_frames == 3
    with pytest.raises(InputError, match="no track"):
        read_video_estimate(path, track=9)


def test_phalp_tracklets_rotation_matrices(tmp_path):
    joblib = pytest.importorskip("joblib")
    poses, trans, betas = _world_motion(6)
    cam_poses, cam_trans = _camera_body(poses, trans, betas)
    mats = Rotation.from_rotvec(cam_poses.reshape(-1, 3)).as_matrix().reshape(6, 24, 3, 3)
    frames = {}
    for t in range(6):
        people = [(7, {"global_orient": mats[t, :1], "body_pose": mats[t, 1:], "betas": betas}, cam_trans[t])]
        if t < 2:  # a second, shorter track
            people.append(
                (
                    3,
                    {
                        "global_orient": np.eye(3)[None],
                        "body_pose": np.tile(np.eye(3), (23, 1, 1)),
                        "betas": np.zeros(10),
                    },
                    np.zeros(3),
                )
            )
        frames[f"{t:06d}.jpg"] = {
            "time": t,
            "tid": [p[0] for p in people],
            "smpl": [p[1] for p in people],
            "camera": [p[2] for p in people],
            "bbox": [np.zeros(4) for _ in people],
        }
    path = tmp_path / "demo.pkl"
    joblib.dump(frames, path, compress=3)
    m = read_video_estimate(path)
    assert m.num_frames == 6 and "phalp track 7" in m.action
    np.testing.assert_allclose(_joints(m.poses, m.betas, m.trans), _joints(poses, betas, trans), atol=1e-4)
    assert read_video_estimate(path, track=3).num_frames == 2


def test_wham_pkl_world_frame_and_npz(tmp_path):
    poses, trans, betas = _world_motion(8)
    # WHAM's world is Y up (its demo's return_y_up) and trans_world is where its SMPL layer puts
    # the hip centre, not SMPL's trans: the reader must undo that offset
    hip_centre = _joints(poses, betas, trans)[:, 1:3].mean(axis=1)
    track = {
        "pose": np.zeros((8, 72)),
        "trans": np.zeros((8, 3)),
        "pose_world": poses.reshape(8, 72),
        "trans_world": hip_centre,
        "betas": np.tile(betas, (8, 1)),
        "verts": np.zeros((8, 4, 3)),
        "frame_ids": np.arange(8),
    }
    pkl = tmp_path / "wham_output.pkl"
    pkl.write_bytes(pickle.dumps({0: track}, protocol=4))
    m = read_video_estimate(pkl)
    np.testing.assert_allclose(_joints(m.poses, m.betas, m.trans), _joints(poses, betas, trans), atol=1e-4)
    npz = tmp_path / "wham.npz"
    np.savez(npz, **track)
    assert is_video_estimate(npz)
    m2 = Motion.load(npz)  # through the core's read_motion dispatch
    np.testing.assert_allclose(m2.poses, m.poses, atol=1e-6)
    amass = tmp_path / "amass.npz"
    np.savez(amass, poses=np.zeros((3, 72)), betas=np.zeros(10), trans=np.zeros((3, 3)), mocap_framerate=30.0)
    assert not is_video_estimate(amass)


def test_bad_estimates_raise_input_error(tmp_path):
    p = tmp_path / "x.pkl"
    p.write_bytes(pickle.dumps({"a": [1, 2, 3]}))
    with pytest.raises(InputError, match="not a VIBE/PARE, PHALP or WHAM"):
        read_video_estimate(p)
    p.write_bytes(pickle.dumps({1: {"pose": np.zeros((4, 70)), "betas": np.zeros((4, 10))}}))
    with pytest.raises(InputError, match="SMPL pose must be"):
        read_video_estimate(p)
    p.write_bytes(pickle.dumps({1: {"pose": np.full((4, 72), np.nan), "betas": np.zeros((4, 10))}}))
    with pytest.raises(InputError, match="NaN"):
        Motion.load(p)
