"""BVH out and in: ``shapecast export`` round trips through shapecast's own reader and converter and
parses with an independent reader (bvhio); MotionBuilder-style files with position channels on
every joint convert; stretching bones warn; the export command's bad input is one line, exit 2."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, smpl_joints_m
from shapecast.cli.main import main
from shapecast.data.formats.bvh import read_bvh
from shapecast.data.formats.bvh_write import export_bvh, write_bvh
from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.data.store import Store
from shapecast.geometry.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from shapecast.retarget.core import Retargeter, canonical_smpl_poses
from shapecast.retarget.infer_map import infer_map
from shapecast.retarget.joint_map import builtin_map, detect_map
from shapecast.sample_data import CMU_SMPL

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def _real_motion(frames: int = 60, seed: int = 1) -> Motion:
    """A real clip (the bundled CMU sample) on a random body shape, with predicted frames marked."""
    with Store(CMU_SMPL) as s:
        motion = s.motion(s.split("test")[0]).slice(0, frames)
    betas = np.random.default_rng(seed).normal(0, 1, 10).astype(np.float32)
    return motion.replace(betas=betas, predicted_from=frames // 2)


def _angle_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) pairs -> (...) angle of a^T b in degrees."""
    return torch.rad2deg(rotmat_to_rotvec(a.transpose(-1, -2) @ b).norm(dim=-1))


def _reference_joints_m(motion: Motion) -> np.ndarray:
    return smpl_joints_m(
        torch.as_tensor(motion.poses, dtype=torch.float64),
        motion.betas,
        torch.as_tensor(motion.trans, dtype=torch.float64),
    ).numpy()


@pytest.mark.parametrize("unit", ["m", "cm"])
def test_export_reads_back_to_1mm_and_001deg(tmp_path, unit):
    motion = _real_motion()
    motion = motion.replace(
        poses=(motion.poses + np.random.default_rng(0).normal(0, 0.3, motion.poses.shape)).astype(np.float32)
    )
    path = tmp_path / "take.bvh"
    export_bvh(motion, path, unit_m={"m": 1.0, "cm": 0.01}[unit])
    rig = read_bvh(path)  # the unit is guessed from the height: metres or centimetres
    assert (
        rig.meta["file_unit_m"] == {"m": 1.0, "cm": 0.01}[unit]
        and rig.fps == motion.fps
        and rig.num_frames == motion.num_frames
    )
    idx = [rig.skeleton.index(n) for n in SMPL_JOINT_NAMES]
    _, positions = rig.forward()
    assert np.abs(positions[:, idx].numpy() - _reference_joints_m(motion)).max() < 1e-3
    local = rotvec_to_rotmat(torch.as_tensor(motion.poses, dtype=torch.float64))
    assert _angle_deg(rig.local_rotmats[:, idx], local).max() < 0.01
    np.testing.assert_allclose(np.ptp(rig.skeleton.rest_positions_m()[idx][:, 1]), 1.6, atol=0.4)  # a person, in metres


def test_export_converts_back_to_the_same_smpl_motion(tmp_path):
    """Exported, read and retargeted (the shipped smpl24 map, the motion's betas, no floor fit), a
    canonical SMPL motion comes back: joints to 1 mm, rotations to 0.01 degrees."""
    motion = _real_motion()
    motion = motion.replace(poses=canonical_smpl_poses(motion.poses, motion.betas).astype(np.float32))
    export_bvh(motion, tmp_path / "take.bvh")
    rig = read_bvh(tmp_path / "take.bvh")
    assert detect_map(rig.skeleton).name == "smpl24" and infer_map(rig.skeleton).joints == builtin_map("smpl24").joints
    back = Retargeter(rig.skeleton, builtin_map("smpl24"), rig.up_axis, motion.betas)(rig, fit_ground=False).motion
    assert np.abs(_reference_joints_m(back) - _reference_joints_m(motion)).max() < 1e-3
    rot = lambda m: rotvec_to_rotmat(torch.as_tensor(m.poses, dtype=torch.float64))  # noqa: E731
    assert _angle_deg(rot(back), rot(motion)).max() < 0.01


def test_exported_file_parses_with_an_independent_reader(tmp_path):
    bvhio = pytest.importorskip("bvhio")
    motion = _real_motion(frames=30)
    export_bvh(motion, tmp_path / "take.bvh")
    container = bvhio.readAsBvh(str(tmp_path / "take.bvh"))
    assert container.FrameCount == 30 and container.FrameTime == pytest.approx(1 / motion.fps)
    root = bvhio.readAsHierarchy(str(tmp_path / "take.bvh"))
    joints = {j.Name: j for j, _, _ in root.layout()}
    assert set(SMPL_JOINT_NAMES) <= set(joints)
    reference = _reference_joints_m(motion)
    for frame in (0, 13, 29):
        root.loadPose(frame)
        world = np.array([list(joints[n].PositionWorld) for n in SMPL_JOINT_NAMES])
        np.testing.assert_allclose(world, reference[frame], atol=1e-4)  # bvhio computes in float32


def test_split_predicted_writes_two_takes(tmp_path, capsys):
    motion = _real_motion(frames=40)
    motion.save(tmp_path / "forecast.npz")
    with pytest.raises(SystemExit) as code:
        main(["export", str(tmp_path / "forecast.npz"), "-o", str(tmp_path / "forecast.bvh"), "--split-predicted"])
    assert code.value.code == 0
    observed, predicted = read_bvh(tmp_path / "forecast_observed.bvh"), read_bvh(tmp_path / "forecast_predicted.bvh")
    assert observed.num_frames == 20 and predicted.num_frames == 20 and not (tmp_path / "forecast.bvh").exists()
    idx = [predicted.skeleton.index(n) for n in SMPL_JOINT_NAMES]
    np.testing.assert_allclose(predicted.forward()[1][:, idx].numpy(), _reference_joints_m(motion)[20:], atol=1e-3)
    out = capsys.readouterr().out
    assert "forecast_observed.bvh: 20 frames" in out and "forecast_predicted.bvh: 20 frames (from frame 20)" in out
    with pytest.raises(SystemExit) as code:  # one take: all frames, the predicted ones named
        main(["export", str(tmp_path / "forecast.npz"), "-o", str(tmp_path / "one.bvh")])
    assert code.value.code == 0 and read_bvh(tmp_path / "one.bvh").num_frames == 40
    assert "predicted from frame 20" in capsys.readouterr().out


def _motionbuilder_style(text: str) -> str:
    """The same BVH with position channels on every joint (MotionBuilder's six), holding the offsets."""
    lines, offsets, out = text.splitlines(), [], []
    in_motion = False
    for line in lines:
        if in_motion:
            out.append(line)
            continue
        stripped = line.strip()
        if stripped.startswith("OFFSET"):
            last_offset = stripped.split()[1:]
        if stripped.startswith("CHANNELS 3"):
            offsets.append(last_offset)
            line = line.replace("CHANNELS 3", "CHANNELS 6 Xposition Yposition Zposition")
        elif stripped.startswith("CHANNELS 6"):
            offsets.append(None)
        in_motion = stripped == "MOTION"
        out.append(line)
    head = out.index("MOTION") + 3
    rows = []
    for row in out[head:]:
        values, k, new = row.split(), 0, []
        for off in offsets:
            if off is None:
                new += values[k : k + 6]
                k += 6
            else:
                new += off + values[k : k + 3]
                k += 3
        rows.append(" ".join(new))
    return "\n".join(out[:head] + rows) + "\n"


def test_motionbuilder_style_bvh_with_six_channels_per_joint_converts(tmp_path, capsys):
    motion = _real_motion(frames=30)
    export_bvh(motion, tmp_path / "three.bvh")
    six = _motionbuilder_style((tmp_path / "three.bvh").read_text())
    assert six.count("CHANNELS 6") == 24
    (tmp_path / "six.bvh").write_text(six)
    three, mb = read_bvh(tmp_path / "three.bvh"), read_bvh(tmp_path / "six.bvh")
    np.testing.assert_allclose(mb.skeleton.offsets_m, three.skeleton.offsets_m, atol=1e-9)
    np.testing.assert_allclose(mb.forward()[1].numpy(), three.forward()[1].numpy(), atol=1e-9)
    with pytest.raises(SystemExit) as code:
        main(["convert", str(tmp_path / "six.bvh"), "-o", str(tmp_path / "six.npz"), "-q"])
    assert code.value.code == 0
    assert "joint map smpl24 (shipped)" in capsys.readouterr().out
    assert Motion.load(tmp_path / "six.npz").num_frames == 30


def test_stretching_bones_warn_and_keep_every_frame(tmp_path, capsys):
    motion = _real_motion(frames=10)
    export_bvh(motion, tmp_path / "three.bvh")
    six = _motionbuilder_style((tmp_path / "three.bvh").read_text()).splitlines()
    head = six.index("MOTION") + 3
    names = [ln.split()[1] for ln in six[:head] if ln.strip().startswith(("ROOT", "JOINT"))]
    col = 6 + 6 * (names.index("left_knee") - 1)  # the root's six, then six per joint
    three = read_bvh(tmp_path / "three.bvh")
    knee = three.skeleton.offsets_m[names.index("left_knee")]
    for i in range(head, len(six)):  # the shin's length: 0 .. +2 cm over the frames
        values = six[i].split()
        values[col + 1] = f"{knee[1] - 0.02 * (i - head) / 9:.6f}"
        six[i] = " ".join(values)
    (tmp_path / "stretch.bvh").write_text("\n".join(six) + "\n")
    with pytest.warns(UserWarning, match=r"stretch the bones of left_knee \(0\.019[89]"):
        rig = read_bvh(tmp_path / "stretch.bvh")
    k = names.index("left_knee")
    np.testing.assert_allclose(rig.skeleton.offsets_m[k, 1], knee[1] - 0.01, atol=1e-6)  # the skeleton: the mean
    np.testing.assert_allclose(
        rig.joint_offsets_m[:, k, 1].numpy(), knee[1] - 0.02 * np.arange(10) / 9, atol=1e-6
    )  # FK: every frame
    moved = rig.forward()[1] - three.forward()[1]
    assert float(moved[:, names.index("left_hip")].abs().max()) < 1e-6 and float(moved[-1, k].norm()) > 0.019
    with pytest.raises(SystemExit) as code:
        main(["convert", str(tmp_path / "stretch.bvh"), "-o", str(tmp_path / "s.npz"), "-q"])
    assert code.value.code == 0
    out = capsys.readouterr().out
    assert re.search(r"warning: .*stretch the bones of left_knee", out) and "Traceback" not in out


def test_root_motion_on_the_child_of_a_static_root_is_kept(tmp_path, recwarn):
    """A MotionBuilder-style file: a static joint_Root at the origin, six channels on every joint, the
    walk in the Hips' translation channels. The path is the file's, and nothing is called stretching."""
    motion = _real_motion(frames=20)
    motion = motion.replace(
        trans=motion.trans + np.linspace(0, 4, 20, dtype=np.float32)[:, None] * np.float32([1, 0, 0])
    )
    export_bvh(motion, tmp_path / "three.bvh")
    three = read_bvh(tmp_path / "three.bvh")
    six = _motionbuilder_style((tmp_path / "three.bvh").read_text()).splitlines()
    head = six.index("MOTION") + 3
    top = next(i for i, ln in enumerate(six) if ln.strip().startswith("ROOT"))
    # The old root becomes a JOINT with six channels under a static ROOT joint_Root.
    placeholder = [
        "ROOT joint_Root",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
    ]
    body = ["JOINT" + six[top].strip()[4:]] + six[top + 1 : head - 3]
    rows = ["0 0 0 0 0 0 " + row for row in six[head:]]
    (tmp_path / "child.bvh").write_text(
        "\n".join(six[:top] + placeholder + body + ["}"] + six[head - 3 : head] + rows) + "\n"
    )
    rig = read_bvh(tmp_path / "child.bvh")
    assert rig.skeleton.joint_names[:2] == ("joint_Root", three.skeleton.joint_names[0])
    assert not [w for w in recwarn if "stretch" in str(w.message)]
    np.testing.assert_allclose(rig.forward()[1][:, 1:].numpy(), three.forward()[1].numpy(), atol=1e-6)
    assert float(rig.forward()[1][-1, 1, 0] - rig.forward()[1][0, 1, 0]) == pytest.approx(4.0, abs=0.05)


def _run(argv) -> int:
    with pytest.raises(SystemExit) as code:
        main(argv)
    return code.value.code


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "file not found"),
        ("truncated", "npz"),
        ("not_smpl", "no 'poses' key"),
        ("suffix", "must end in .bvh"),
        ("onnx_without_checkpoint", "--checkpoint"),
        ("checkpoint_to_bvh", "must end in .onnx"),
        ("no_predicted_frames", "no predicted frames"),
        ("same_file", "overwrite the input"),
        ("unit", "--unit must be"),
    ],
)
def test_export_bad_input_is_one_line_exit_2(tmp_path, capsys, case, message):
    good = tmp_path / "m.npz"
    Motion(poses=np.zeros((8, 24, 3)), trans=np.zeros((8, 3)), fps=25.0).save(good)
    out = tmp_path / "out.bvh"
    argv = {
        "missing": ["export", str(tmp_path / "nope.npz"), "-o", str(out)],
        "truncated": ["export", str(tmp_path / "cut.npz"), "-o", str(out)],
        "not_smpl": ["export", str(tmp_path / "h36m.npz"), "-o", str(out)],
        "suffix": ["export", str(good), "-o", str(tmp_path / "out.fbx")],
        "onnx_without_checkpoint": ["export", str(good), "-o", str(tmp_path / "model.onnx")],
        "checkpoint_to_bvh": ["export", "--checkpoint", str(tmp_path / "c.pt"), "-o", str(out)],
        "no_predicted_frames": ["export", str(good), "-o", str(out), "--split-predicted"],
        "same_file": ["export", str(good), "-o", str(good)],
        "unit": ["export", str(good), "-o", str(out), "--unit", "inch"],
    }[case]
    (tmp_path / "cut.npz").write_bytes(good.read_bytes()[:100])
    SkeletonMotion(np.zeros((8, 99), np.float32), "h36m99", 25.0).save(tmp_path / "h36m.npz")
    assert _run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and not (tmp_path / "out_observed.bvh").exists()


@pytest.mark.skipif(not (SHARED / "cmu-bvh").is_dir(), reason="../shared absent")
def test_any_rig_motion_writes_and_reads_back(tmp_path):
    """``write_bvh`` of a real rig (CMU 30 joints, zero-length bones, several End Sites, ZXY files)."""
    rig = read_bvh(SHARED / "cmu-bvh" / "131_01.bvh").slice(0, 50)
    write_bvh(tmp_path / "again.bvh", rig, unit_m=rig.meta["file_unit_m"])
    again = read_bvh(tmp_path / "again.bvh", unit_m=rig.meta["file_unit_m"])
    assert again.skeleton.joint_names == rig.skeleton.joint_names and again.fps == rig.fps
    np.testing.assert_allclose(again.forward()[1].numpy(), rig.forward()[1].numpy(), atol=1e-5)
    assert _angle_deg(again.local_rotmats, rig.local_rotmats).max() < 1e-3
