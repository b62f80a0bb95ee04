"""Readers of every format on small fixtures, auto-detection, real CMU files, and bad input."""

import numpy as np
import pytest
from core_fixtures import SHARED, write_amass_npz, write_text_table, write_thesis_h5

from shapecast.data.formats import (
    SkeletonMotion,
    detect_format,
    iter_sequences,
    read_amass_npz,
    read_any,
    read_motion,
)
from shapecast.data.formats.thesis import thesis_key_info
from shapecast.data.motion import Motion
from shapecast.errors import InputError


@pytest.mark.parametrize("width,model", [(72, "smpl"), (156, "smplh"), (165, "smplx")])
def test_amass_pose_widths_map_to_smpl24(tmp_path, width, model):
    data = write_amass_npz(tmp_path / "a.npz", frames=50, width=width)
    m = read_amass_npz(tmp_path / "a.npz")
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


def test_amass_frame_rate_key_variants_and_str_gender(tmp_path):
    write_amass_npz(tmp_path / "x.npz", width=165, fps=60, frame_rate_key="mocap_frame_rate", gender="male", betas=10)
    m = read_any(tmp_path / "x.npz")
    assert m.fps == 60 and m.gender == "male"
    assert detect_format(tmp_path / "x.npz") == "amass"


def test_amass_split_root_orient_pose_body_layout(tmp_path):
    rng = np.random.default_rng(4)
    root, body = rng.normal(0, 0.3, (9, 3)), rng.normal(0, 0.3, (9, 63))
    np.savez(tmp_path / "s.npz", root_orient=root, pose_body=body, trans=np.zeros((9, 3)), betas=np.zeros(16), mocap_frame_rate=30.0, gender="neutral")
    m = read_any(tmp_path / "s.npz")
    np.testing.assert_allclose(m.poses[:, 0], root, rtol=1e-6)
    np.testing.assert_allclose(m.poses[:, 1:22].reshape(9, 63), body, rtol=1e-6)
    assert not m.poses[:, 22:].any() and m.fps == 30


def test_own_motion_npz_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    m = Motion(rng.normal(0, 0.3, (20, 24, 3)), rng.normal(0, 1, 10), rng.normal(0, 1, (20, 3)), fps=25, gender="female", subject="S9", action="walking", predicted_from=10)
    m.save(tmp_path / "m.npz")
    back = Motion.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.poses, m.poses)
    np.testing.assert_array_equal(back.trans, m.trans)
    assert (back.fps, back.gender, back.subject, back.action, back.predicted_from) == (25, "female", "S9", "walking", 10)
    # AMASS-style keys: other tools read our files
    with np.load(tmp_path / "m.npz") as z:
        assert z["poses"].shape == (20, 72) and float(z["mocap_framerate"]) == 25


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
    assert (m.representation, m.action, m.subaction, m.meta["split"], m.fps) == ("cmu117", "basketball_signal", "3", "train", 120.0)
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
