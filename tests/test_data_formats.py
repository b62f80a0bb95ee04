"""Readers of every format on small fixtures, auto-detection, real CMU files, and bad input."""

import numpy as np
import pytest
import torch
from fixtures_data import SHARED, write_amass_npz, write_text_table, write_thesis_h5

from shapecast.body.smpl import smpl_joints_m
from shapecast.data.formats import (
    SkeletonMotion,
    detect_format,
    iter_sequences,
    read_amass_npz,
    read_any,
    read_motion,
)
from shapecast.data.formats.amass import save_amass
from shapecast.data.formats.thesis import thesis_key_info
from shapecast.data.motion import Motion
from shapecast.data.world import UP_AXES, change_world_frame, rotation_to_y_up
from shapecast.errors import InputError


@pytest.mark.parametrize("width,model", [(72, "smpl"), (156, "smplh"), (165, "smplx")])
def test_amass_pose_widths_map_to_smpl24(tmp_path, width, model):
    data = write_amass_npz(tmp_path / "a.npz", frames=50, width=width)
    # up="y": the pose mapping alone, no change of world frame (the default turns Z up to Y up)
    m = read_amass_npz(tmp_path / "a.npz", up="y")
    assert isinstance(m, Motion) and m.poses.shape == (50, 24, 3) and m.fps == 120
    # root + 21 body joints exact in every model
    np.testing.assert_allclose(m.poses[:, :22].reshape(50, 66), data["poses"][:, :66], rtol=1e-6)
    if width == 72:
        np.testing.assert_allclose(m.poses[:, 22:].reshape(50, 6), data["poses"][:, 66:72], rtol=1e-6)
    else:  # SMPL-H/X have no SMPL hand joints: zero, never the index finger's values
        assert not m.poses[:, 22:].any()
    np.testing.assert_allclose(m.betas, data["betas"][:10], rtol=1e-6)
    assert m.gender == "female"
    np.testing.assert_allclose(m.trans, data["trans"], rtol=1e-6)
    y_up = read_amass_npz(tmp_path / "a.npz")
    poses, trans = change_world_frame(m.poses, m.trans, m.betas, UP_AXES["z"], m.gender)
    np.testing.assert_allclose(y_up.poses, poses, atol=1e-6)
    np.testing.assert_allclose(y_up.trans, trans, atol=1e-6)
    np.testing.assert_array_equal(y_up.poses[:, 1:], m.poses[:, 1:])  # only the root turns


def test_amass_frame_rate_key_variants_and_str_gender(tmp_path):
    write_amass_npz(tmp_path / "x.npz", width=165, fps=60, frame_rate_key="mocap_frame_rate", gender="male", betas=10)
    m = read_any(tmp_path / "x.npz")
    assert m.fps == 60 and m.gender == "male"
    assert detect_format(tmp_path / "x.npz") == "amass"


def test_amass_split_root_orient_pose_body_layout(tmp_path):
    rng = np.random.default_rng(4)
    root, body = rng.normal(0, 0.3, (9, 3)), rng.normal(0, 0.3, (9, 63))
    np.savez(
        tmp_path / "s.npz",
        root_orient=root,
        pose_body=body,
        trans=np.zeros((9, 3)),
        betas=np.zeros(16),
        mocap_frame_rate=30.0,
        gender="neutral",
    )
    assert detect_format(tmp_path / "s.npz") == "amass"
    m = read_amass_npz(tmp_path / "s.npz", up="y")  # the layout alone, without the Z-up -> Y-up turn
    np.testing.assert_allclose(m.poses[:, 0], root, rtol=1e-6)
    np.testing.assert_allclose(m.poses[:, 1:22].reshape(9, 63), body, rtol=1e-6)
    assert not m.poses[:, 22:].any() and m.fps == 30


def test_own_motion_npz_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    m = Motion(
        rng.normal(0, 0.3, (20, 24, 3)),
        rng.normal(0, 1, 10),
        rng.normal(0, 1, (20, 3)),
        fps=25,
        gender="female",
        subject="S9",
        action="walking",
        predicted_from=10,
    )
    m.save(tmp_path / "m.npz")
    back = Motion.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.poses, m.poses)
    np.testing.assert_array_equal(back.trans, m.trans)
    assert (back.fps, back.gender, back.subject, back.action, back.predicted_from) == (
        25,
        "female",
        "S9",
        "walking",
        10,
    )
    # AMASS-style keys: other tools read our files; up_axis "y" keeps ours from being turned as AMASS
    with np.load(tmp_path / "m.npz") as z:
        assert z["poses"].shape == (20, 72) and float(z["mocap_framerate"]) == 25 and str(z["up_axis"]) == "y"
    # files saved before the marker: predicted_from (always written by Motion.save) says Y up
    with np.load(tmp_path / "m.npz") as z:
        np.savez(tmp_path / "old.npz", **{k: z[k] for k in z.files if k != "up_axis"})
    old = read_motion(tmp_path / "old.npz")
    np.testing.assert_array_equal(old.poses, m.poses)
    np.testing.assert_array_equal(old.trans, m.trans)


def _upright_amass(path, frames=6):
    """An AMASS-layout file (Z up): root +90 deg about x stands the body up along +z, pelvis 0.9 m up."""
    path.parent.mkdir(parents=True, exist_ok=True)
    poses = np.zeros((frames, 156))
    poses[:, 0] = np.pi / 2
    poses[:, 3:66] = np.random.default_rng(3).normal(0, 0.05, (frames, 63))
    trans = np.stack([np.linspace(0, 0.5, frames), np.full(frames, 0.2), np.full(frames, 0.9)], 1)
    np.savez(
        path, poses=poses, trans=trans, betas=np.zeros(16), mocap_framerate=np.float64(120), gender=np.str_("male")
    )
    return poses, trans


def _joints(m: Motion) -> np.ndarray:
    return smpl_joints_m(
        torch.as_tensor(m.poses), torch.as_tensor(m.betas), torch.as_tensor(m.trans), gender=m.gender
    ).numpy()


def test_amass_z_up_is_read_standing_along_y(tmp_path):
    _, trans = _upright_amass(tmp_path / "walk_poses.npz")
    m = read_any(tmp_path / "walk_poses.npz")
    joints = _joints(m)  # (T, 24, 3)
    pelvis, head, feet = joints[:, 0], joints[:, 15], joints[:, [10, 11]]
    assert (head[:, 1] - pelvis[:, 1] > 0.4).all()
    np.testing.assert_allclose(pelvis[:, 1], 0.9, atol=0.05)
    assert (np.abs(feet[..., 1]) < 0.1).all()
    # facing +z with zero root rotation; AMASS's x is kept, its y (horizontal) becomes -z
    np.testing.assert_allclose(m.poses[:, 0], 0, atol=1e-6)
    np.testing.assert_allclose(pelvis[:, 0] - pelvis[0, 0], trans[:, 0] - trans[0, 0], atol=1e-6)
    np.testing.assert_allclose(pelvis[:, 2], pelvis[0, 2], atol=1e-6)
    # read as if Y up (the old behaviour), the same file lies on the floor
    flat = _joints(read_amass_npz(tmp_path / "walk_poses.npz", up="y"))
    assert abs(flat[0, 15, 1] - flat[0, 0, 1]) < 0.1
    with pytest.raises(InputError, match="up axis"):
        read_amass_npz(tmp_path / "walk_poses.npz", up="x")


def test_save_amass_writes_z_up_and_round_trips(tmp_path):
    poses, trans = _upright_amass(tmp_path / "src.npz")
    m = read_any(tmp_path / "src.npz")
    save_amass(m, tmp_path / "out.npz")
    with np.load(tmp_path / "out.npz") as z:
        assert set(z.files) == {"poses", "trans", "betas", "mocap_framerate", "gender"}
        assert z["poses"].shape == (6, 156) and z["betas"].shape == (16,) and float(z["mocap_framerate"]) == 120
        assert str(z["gender"]) == "male"
        # other tools' frame: the source file's values back
        np.testing.assert_allclose(z["trans"], trans, atol=1e-6)
        np.testing.assert_allclose(z["poses"][:, :66], poses[:, :66], atol=1e-6)
        assert not z["poses"][:, 66:].any()
    back = read_any(tmp_path / "out.npz")
    np.testing.assert_allclose(back.poses, m.poses, atol=1e-6)
    np.testing.assert_allclose(back.trans, m.trans, atol=1e-6)
    assert (back.fps, back.gender) == (m.fps, m.gender)
    # a shapecast motion with every joint set: "smpl" keeps all 72 values
    rng = np.random.default_rng(5)
    own = Motion(rng.normal(0, 0.4, (7, 24, 3)), rng.normal(0, 1, 10), rng.normal(0, 1, (7, 3)), fps=30)
    save_amass(own, tmp_path / "own.npz", body_model="smpl")
    with np.load(tmp_path / "own.npz") as z:
        assert z["poses"].shape == (7, 72) and z["betas"].shape == (10,)
    again = read_amass_npz(tmp_path / "own.npz")
    np.testing.assert_allclose(again.poses, own.poses, atol=1e-5)
    np.testing.assert_allclose(again.trans, own.trans, atol=1e-5)
    np.testing.assert_allclose(_joints(again), _joints(own), atol=1e-5)
    with pytest.raises(InputError, match="body model"):
        save_amass(own, tmp_path / "x.npz", body_model="smplx")
    assert not (tmp_path / "x.npz").exists()


def test_packed_amass_store_is_y_up(tmp_path):
    from shapecast.data.packing import pack
    from shapecast.data.store import Store

    _upright_amass(tmp_path / "amass" / "ACCAD" / "Male1" / "walk_poses.npz", frames=12)
    pack("amass", tmp_path / "amass", tmp_path / "a.h5", fps=30, progress=False)
    with Store(tmp_path / "a.h5") as store:
        m = store.motion("ACCAD.Male1.walk_poses")
    joints = _joints(m)
    np.testing.assert_allclose(m.poses[:, 0], 0, atol=1e-6)  # smpl72 root orientation: upright
    np.testing.assert_allclose(joints[:, 0, 1], 0.9, atol=0.05)
    assert (joints[:, 15, 1] - joints[:, 0, 1] > 0.4).all()


def test_change_world_frame_turns_the_joints_rigidly():
    rng = np.random.default_rng(6)
    poses, trans, betas = rng.normal(0, 0.5, (5, 24, 3)), rng.normal(0, 1, (5, 3)), rng.normal(0, 1, 10)
    f = rotation_to_y_up("z")
    new_poses, new_trans = change_world_frame(poses, trans, betas, f)
    before = smpl_joints_m(torch.as_tensor(poses), torch.as_tensor(betas), torch.as_tensor(trans)).numpy()
    after = smpl_joints_m(torch.as_tensor(new_poses), torch.as_tensor(betas), torch.as_tensor(new_trans)).numpy()
    np.testing.assert_allclose(after, before @ f.T, atol=1e-9)
    np.testing.assert_allclose(f @ [0, 0, 1], [0, 1, 0])
    np.testing.assert_allclose(f @ [1, 0, 0], [1, 0, 0])


def test_h36m_text_reader_and_detection(tmp_path):
    path = tmp_path / "S9" / "walkingdog_2.txt"
    ref = write_text_table(path, 40, 99)
    m = read_any(path)
    assert isinstance(m, SkeletonMotion) and m.representation == "h36m99"
    assert (m.subject, m.action, m.subaction, m.fps, m.num_joints) == ("S9", "walkingdog", "2", 50.0, 32)
    np.testing.assert_allclose(m.features, ref, rtol=1e-6)  # raw values, mm translation kept
    np.testing.assert_allclose(m.root_position_m().numpy(), ref[:, :3] / 1000, rtol=1e-6)
    assert detect_format(path) == "h36m"
    with pytest.raises(InputError, match="not SMPL"):
        read_motion(path)


def test_cmu_text_reader_fixture(tmp_path):
    path = tmp_path / "train" / "basketball_signal" / "basketball_signal_3.txt"
    write_text_table(path, 30, 117)
    m = read_any(path)
    assert (m.representation, m.action, m.subaction, m.meta["split"], m.fps) == (
        "cmu117",
        "basketball_signal",
        "3",
        "train",
        120.0,
    )
    assert m.local_rotmats().shape == (30, 38, 3, 3) and m.joints_m().shape == (30, 38, 3)


@pytest.mark.skipif(not (SHARED / "data/cmu-li2018").exists(), reason="../shared absent")
def test_real_cmu_files_read():
    files = sorted((SHARED / "data/cmu-li2018").glob("*/*/*.txt"))
    assert len(files) > 50
    for path in files[::10]:
        m = read_any(path)
        assert m.features.shape[1] == 117 and m.num_frames > 100 and np.isfinite(m.features).all()


def test_thesis_layout_key_mapping(tmp_path):
    # Table 1 with S5 at 176 (section 4.3.1.1), S11 without Directions and Phoning, Table 2 order
    assert thesis_key_info(0) == ("S1", "directions", "1")
    assert thesis_key_info(1) == ("S1", "directions", "2")
    assert thesis_key_info(29) == ("S1", "walkingtogether", "2")
    assert thesis_key_info(30) == ("S6", "directions", "1")
    assert thesis_key_info(150) == ("S11", "discussion", "1")
    assert thesis_key_info(157) == ("S11", "posing", "2")
    assert thesis_key_info(175) == ("S11", "walkingtogether", "2")
    assert thesis_key_info(176) == ("S5", "directions", "1")
    assert thesis_key_info(205) == ("S5", "walkingtogether", "2")
    path = tmp_path / "thesis.h5"
    write_thesis_h5(path, frames=12, keys=[0, 1, 176])
    assert detect_format(path) == "thesis"
    seqs = list(iter_sequences(path))
    assert len(seqs) == 12  # 3 keys x 4 cameras
    name, motion, attrs = seqs[0]
    assert name == "S1.directions_1.cam0" and motion.poses.shape == (12, 24, 3) and motion.fps == 50
    assert attrs["camera"] == 0 and motion.betas.shape == (10,)
    one = read_any(path, sequence="S5.directions_1.cam3")
    assert one.subject == "S5"
    with pytest.raises(InputError, match="several sequences"):
        read_any(path)


def _corrupt(tmp_path, name, content: bytes):
    p = tmp_path / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(content)
    return p


def test_bad_input_raises_input_error_naming_the_file(tmp_path):
    good = tmp_path / "good.npz"
    write_amass_npz(good, frames=20, width=72)
    cases = {
        "missing": tmp_path / "nope.npz",
        "folder": tmp_path,
        "empty": _corrupt(tmp_path, "empty.txt", b""),
        "foreign": _corrupt(tmp_path, "img.png", b"\x89PNG\r\n\x1a\n" + b"\0" * 100),
        "truncated npz": _corrupt(tmp_path, "trunc.npz", good.read_bytes()[:300]),
        "text of wrong width": _corrupt(tmp_path, "S1/walking_1.txt", b"1,2,3\n4,5,6\n"),
    }
    for label, path in cases.items():
        with pytest.raises(InputError) as e:
            read_any(path)
        assert e.value.path is not None, label
    # truncated last line of an H3.6M file, NaN values, wrong pose width, missing keys, NaN poses
    rows = "\n".join(",".join(["0.1"] * 99) for _ in range(5))
    with pytest.raises(InputError, match="values per line|columns"):
        read_any(_corrupt(tmp_path, "S1/eating_1.txt", (rows + "\n" + ",".join(["0.1"] * 40)).encode()))
    with pytest.raises(InputError, match="NaN"):
        read_any(_corrupt(tmp_path, "S1/eating_2.txt", (rows + "\n" + ",".join(["nan"] * 99)).encode()))
    np.savez(tmp_path / "w.npz", poses=np.zeros((5, 70)), mocap_framerate=30)
    with pytest.raises(InputError, match="72"):
        read_any(tmp_path / "w.npz")
    np.savez(tmp_path / "k.npz", trans=np.zeros((5, 3)))
    with pytest.raises(InputError, match="poses"):
        read_any(tmp_path / "k.npz")
    np.savez(tmp_path / "f.npz", poses=np.zeros((5, 72)))
    with pytest.raises(InputError, match="frame rate"):
        read_any(tmp_path / "f.npz")
    bad = np.zeros((5, 72))
    bad[2, 7] = np.inf
    np.savez(tmp_path / "n.npz", poses=bad, mocap_framerate=30)
    with pytest.raises(InputError, match="NaN or Inf"):
        read_any(tmp_path / "n.npz")
    np.savez(tmp_path / "shape.npz", betas=np.zeros(16), gender="male")
    with pytest.raises(InputError, match="shape file"):
        read_any(tmp_path / "shape.npz")


def run_cli(*args) -> int:
    from shapecast.cli.main import main

    try:
        main([str(a) for a in args])
    except SystemExit as e:
        return int(e.code or 0)
    return 0


def test_cli_info_every_format(tmp_path, capsys):

    write_amass_npz(tmp_path / "a.npz", frames=24, width=156, fps=120)
    write_text_table(tmp_path / "S5" / "phoning_1.txt", 10, 99)
    write_text_table(tmp_path / "test" / "jumping" / "jumping_1.txt", 10, 117)
    write_thesis_h5(tmp_path / "t.h5", frames=6, keys=[176, 177])
    for path, expect in [
        (tmp_path / "a.npz", ["amass", "24", "120", "0.20 s", "SMPL"]),
        (tmp_path / "S5" / "phoning_1.txt", ["h36m", "h36m99", "32", "phoning", "S5"]),
        (tmp_path / "test" / "jumping" / "jumping_1.txt", ["cmu", "38", "jumping"]),
        (tmp_path / "t.h5", ["thesis", "sequences", "S5", "directions"]),
    ]:
        assert run_cli("info", path) == 0
        out = capsys.readouterr().out
        for word in expect:
            assert word in out, (path, word)
    assert run_cli("info", tmp_path / "missing.npz") == 2
    err = capsys.readouterr().err
    assert "missing.npz" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.skipif(not (SHARED / "data/cmu-bvh").exists(), reason="../shared absent")
def test_mocap_rigs_are_detected_and_not_taken_for_smpl(capsys):
    bvh = SHARED / "data/cmu-bvh/131_01.bvh"
    amc = SHARED / "data/cmu-asfamc/01_01.amc"
    assert detect_format(bvh) == "bvh" and detect_format(amc) == "asf-amc"
    with pytest.raises(InputError, match="not SMPL"):
        read_motion(bvh)
    assert run_cli("info", bvh) == 0
    out = capsys.readouterr().out
    assert "bvh" in out and "120" in out
