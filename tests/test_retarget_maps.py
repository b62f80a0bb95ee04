"""Joint maps (YAML), their errors, and the ``shapecast convert`` command end to end on a fixture."""

import json

import numpy as np
import pytest
import yaml

from shapecast.body.skeletons import cmu_skeleton
from shapecast.body.smpl import SMPL_JOINT_NAMES
from shapecast.cli.main import main
from shapecast.data.motion import Motion
from shapecast.errors import InputError
from shapecast.retarget.core import Retargeter
from shapecast.retarget.joint_map import builtin_map, builtin_map_names, detect_map, load_joint_map


def test_shipped_maps_load_and_name_smpl_joints():
    assert set(builtin_map_names()) >= {"cmu38", "cmu_asf", "cmu_bvh30", "cmu_bvh30b", "salsa42"}
    for name in builtin_map_names():
        m = builtin_map(name)
        assert set(m.joints) <= set(SMPL_JOINT_NAMES) and m.up == "y"
    assert builtin_map("cmu_asf").joints == builtin_map("cmu38").joints  # via "base: cmu38"
    assert detect_map(cmu_skeleton()).joints == builtin_map("cmu38").joints


def test_missing_joint_gives_a_clear_error(tmp_path):
    data = {"name": "mine", "joints": dict(builtin_map("cmu38").joints, left_knee="lknee_typo")}
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(data))
    jm = load_joint_map(path)
    with pytest.raises(InputError, match="'lknee_typo'") as err:
        jm.indices(cmu_skeleton())
    assert err.value.path == str(path)


@pytest.mark.parametrize(
    "content, message",
    [
        ("joints: [1, 2]", "'joints' mapping"),
        ("joints: {pelvis: root, knee_left: ltibia}", "not SMPL joints"),
        ("joints: {pelvis: root}", "must map"),
        (
            "joints: {pelvis: root, left_hip: lfemur, right_hip: lfemur, left_knee: a, right_knee: b, left_ankle: c, "
            "right_ankle: d}",
            "several",
        ),
        ("up: w\njoints: {pelvis: root}", "up must be"),
        ("joints: {pelvis: [unclosed", "not valid YAML"),
    ],
)
def test_malformed_maps(tmp_path, content, message):
    path = tmp_path / "m.yaml"
    path.write_text(content)
    with pytest.raises(InputError, match=message):
        load_joint_map(path)


def test_map_against_the_hierarchy_is_checked(tmp_path):
    joints = dict(builtin_map("cmu38").joints, left_knee="rtibia", right_knee="ltibia")
    path = tmp_path / "swapped.yaml"
    path.write_text(yaml.safe_dump({"joints": joints}))
    with pytest.raises(InputError, match="not below"):
        Retargeter(cmu_skeleton(), load_joint_map(path))


def _cmu_text_fixture(path, frames: int = 40) -> None:
    """A CMU exponential-map text clip made by the inverse retargeting of a synthetic walk-ish motion."""
    rt = Retargeter(cmu_skeleton(), builtin_map("cmu38"))
    t = np.arange(frames) / 120.0
    poses = np.zeros((frames, 24, 3), np.float32)
    poses[:, 1, 0] = 0.4 * np.sin(2 * np.pi * t)
    poses[:, 2, 0] = -0.4 * np.sin(2 * np.pi * t)
    poses[:, 4, 0] = 0.3 * (1 - np.cos(2 * np.pi * t))
    trans = np.stack([0 * t, 1.3 + 0 * t, 0.1 * t], axis=1).astype(np.float32)
    rig = rt.to_rig(Motion(poses=poses, trans=trans, fps=120.0))
    from shapecast.geometry.rotations import rotmat_to_rotvec

    rowvec = rotmat_to_rotvec(rig.local_rotmats.transpose(-1, -2)).reshape(frames, -1).numpy()
    root_units = rig.root_position_m.numpy() / (0.0254 / 0.45)
    np.savetxt(path, np.concatenate([root_units, rowvec], axis=1), delimiter=",", fmt="%.9g")


def test_convert_cli_writes_motion_and_report(tmp_path, capsys):
    clip = tmp_path / "walk_1.txt"
    _cmu_text_fixture(clip)
    out, report = tmp_path / "walk.npz", tmp_path / "walk.json"
    with pytest.raises(SystemExit) as code:
        main(
            [
                "convert",
                str(clip),
                "-o",
                str(out),
                "--report",
                str(report),
                "--fps",
                "30",
                "--contact-sheet",
                str(tmp_path / "s.png"),
            ]
        )
    assert code.value.code == 0
    printed = capsys.readouterr().out
    assert "retarget quality" in printed and "limbs" in printed and "skating" in printed
    motion = Motion.load(out)
    assert motion.fps == 30.0 and motion.poses.shape[1:] == (24, 3)
    data = json.loads(report.read_text())
    for key in (
        "limb_mean_deg",
        "limb_p99_deg",
        "torso_mean_deg",
        "skate_source_cm_s",
        "skate_converted_cm_s",
        "penetration_cm",
    ):
        assert key in data
    assert data["limb_mean_deg"] < 1e-3 and data["frames"] == 40
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_convert_cli_bad_map_is_one_line_exit_2(tmp_path, capsys):
    clip = tmp_path / "walk_1.txt"
    _cmu_text_fixture(clip, 10)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"joints": dict(builtin_map("cmu38").joints, head="skull")}))
    with pytest.raises(SystemExit) as code:
        main(["convert", str(clip), "-o", str(tmp_path / "o.npz"), "--map", str(bad)])
    assert code.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "skull" in err and len(err.splitlines()) <= 2 and "Traceback" not in err
    assert not (tmp_path / "o.npz").exists()


def test_retarget_report_cli_writes_markdown(tmp_path, capsys):
    clips = [tmp_path / "a_1.txt", tmp_path / "b_2.txt"]
    for c in clips:
        _cmu_text_fixture(c, 20)
    md, js = tmp_path / "t.md", tmp_path / "t.json"
    with pytest.raises(SystemExit) as code:
        main(["retarget-report", *map(str, clips), "--markdown", str(md), "--json", str(js)])
    assert code.value.code == 0
    lines = md.read_text().splitlines()
    assert (
        lines[0].startswith("| file | map | frames | trunk vs source deg | head height vs source | limb mean deg")
        and len(lines) == 4
    )
    assert lines[0].endswith("| misses | gate |")
    assert "a_1.txt" in lines[2] and "cmu38" in lines[2] and lines[2].endswith("| pass |")
    assert len(json.loads(js.read_text())) == 2
