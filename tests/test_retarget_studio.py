"""Studio motion in (issue 24), on the rig zoo (real takes rewritten exactly into production rigs,
``shapecast.retarget.zoo``): every zoo rig converts without a map to its take's own SMPL pose; the
gate fails a broken conversion (convert exits 2, pack skips the file and counts it); a map's length
unit reaches the reader; predict, render, view and export take a studio BVH directly."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from shapecast.cli.main import main
from shapecast.data.formats.bvh import read_bvh
from shapecast.data.formats.bvh_write import write_bvh
from shapecast.data.motion import Motion
from shapecast.data.store import Store
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.retarget import read_rig, retarget
from shapecast.retarget.gate import gate_failures, load_gate
from shapecast.retarget.joint_map import load_joint_map
from shapecast.retarget.report import quality_report
from shapecast.retarget.zoo import build_rig, original_take, write_zoo, zoo_specs
from shapecast.retarget.zoo_conventions import TAKES

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
FRAMES = 300  # 2.5 s at 120 Hz: enough for a 2 s forecast input


@pytest.fixture(scope="module")
def originals():
    if not SHARED.is_dir():
        pytest.skip("../shared data not present")
    return {take: original_take(SHARED, take).slice(0, FRAMES) for take in TAKES}


@pytest.fixture(scope="module")
def zoo(originals):
    return {spec.name: build_rig(spec, originals[spec.take]) for spec in zoo_specs()}


@pytest.fixture(scope="module")
def written(zoo, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("zoo")
    write_zoo(folder, list(zoo.values()))
    return folder


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 24, 3) axis-angle pairs -> (T, 24) angle of R_a^T R_b in degrees."""
    ra, rb = (rotvec_to_rotmat(torch.as_tensor(x, dtype=torch.float64)) for x in (a, b))
    cos = (((ra.transpose(-1, -2) @ rb).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return np.degrees(torch.arccos(cos).numpy())


def _run(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as code:
        main(argv)
    return code.value.code


@pytest.mark.parametrize("name", [s.name for s in zoo_specs()])
def test_each_zoo_rig_converts_without_a_map_to_its_takes_own_pose(name, zoo, originals, written, recwarn):
    z = zoo[name]
    rig, result = retarget(read_rig(written / f"{name}.bvh"))  # unit guessed, map inferred
    assert result.retargeter.joint_map.extra.get("inferred")
    _, expected = retarget(originals[z.take])
    per_joint = np.median(_angles_deg(result.motion.poses, expected.motion.poses), axis=0)
    assert per_joint.max() <= 2.0, f"{name}: worst joint median {per_joint.max():.2f} deg"
    assert 100 * np.abs(result.motion.trans - expected.motion.trans).max() <= 1.0
    assert gate_failures(quality_report(rig, result), load_gate()) == []
    assert not [
        w for w in recwarn if "stretch" in str(w.message)
    ]  # animated leaves and root motion are not stretching bones


def _rest_trusted(tmp_path: Path, file: Path) -> Path:
    """The inferred map of ``file``, saying wrongly that the rig's rest pose is its standing body."""
    saved = tmp_path / "map.yaml"
    assert _run(["convert", str(file), "-o", str(tmp_path / "good.npz"), "--save-map", str(saved), "-q"]) == 0
    data = yaml.safe_load(saved.read_text())
    data["reference"] = "rest"
    broken = tmp_path / "broken.yaml"
    broken.write_text(yaml.safe_dump(data))
    return broken


def test_the_gate_fails_a_broken_conversion_convert_exits_2_and_writes_nothing(tmp_path, written, capsys):
    file = written / "humanik_messy.bvh"  # six channels, a static root, rest offsets along local +x
    # The rig's zero rotations trusted as its standing pose: the body folds over at the waist.
    assert _run(["convert", str(file), "-o", str(tmp_path / "a.npz"), "--reference", "rest", "-q"]) == 2
    err = capsys.readouterr().err
    trunk = re.search(r"gate failed: trunk differs by (\d+\.\d) deg .*; head height differs by (\d+) %", err)
    assert trunk and float(trunk[1]) > 45 and int(trunk[2]) > 15 and "nothing written" in err and "Traceback" not in err
    assert not (tmp_path / "a.npz").exists()
    broken = _rest_trusted(tmp_path, file)
    capsys.readouterr()
    assert _run(["convert", str(file), "-o", str(tmp_path / "b.npz"), "--map", str(broken), "-q"]) == 2
    assert "gate failed" in capsys.readouterr().err and not (tmp_path / "b.npz").exists()
    # Written anyway only when asked, and then with the failure said.
    assert _run(["convert", str(file), "-o", str(tmp_path / "c.npz"), "--map", str(broken), "--no-gate", "-q"]) == 0
    assert "gate failed, written anyway" in capsys.readouterr().out and (tmp_path / "c.npz").exists()


def test_pack_skips_a_file_that_fails_the_gate_with_one_line_and_counts_it(tmp_path, written, capsys):
    takes = tmp_path / "takes"
    takes.mkdir()
    for name in ("humanik_messy", "mixamo"):
        (takes / f"{name}.bvh").write_bytes((written / f"{name}.bvh").read_bytes())
    broken = _rest_trusted(tmp_path, takes / "humanik_messy.bvh")
    capsys.readouterr()
    assert (
        _run(["pack", "bvh", str(takes), "-o", str(tmp_path / "t.h5"), "--map", str(broken), "--fps", "30", "-q"]) == 0
    )
    captured = capsys.readouterr()
    out = captured.out + captured.err
    skipped = [line for line in out.splitlines() if line.startswith("warning: skipped")]
    assert len(skipped) == 1 and "humanik_messy.bvh" in skipped[0] and "failed the gate" in skipped[0]
    assert "1 sequences" in out and "skipped 1 file(s)" in out
    with Store(tmp_path / "t.h5") as store:
        assert store.sequence_names() == ["mixamo"]


def test_the_maps_length_unit_reaches_the_reader(tmp_path, zoo, written, capsys):
    """A BVH in feet: no unit guess fits its height; the saved map with length_unit_m reads it, and the
    conversion is the same as the centimetre file's."""
    z = zoo["mixamo"]
    feet = tmp_path / "feet.bvh"
    write_bvh(feet, z.rig, unit_m=0.3048)
    assert _run(["convert", str(feet), "-o", str(tmp_path / "f.npz"), "-q"]) == 2
    assert "cannot tell this BVH's length unit" in capsys.readouterr().err
    saved = tmp_path / "mixamo.yaml"
    assert (
        _run(["convert", str(written / "mixamo.bvh"), "-o", str(tmp_path / "cm.npz"), "--save-map", str(saved), "-q"])
        == 0
    )
    data = yaml.safe_load(saved.read_text())
    data["length_unit_m"] = 0.3048
    saved.write_text(yaml.safe_dump(data))
    rig = read_rig(feet, load_joint_map(saved))
    assert rig.meta["file_unit_m"] == 0.3048 and not rig.meta["unit_guessed"]
    assert _run(["convert", str(feet), "-o", str(tmp_path / "f.npz"), "--map", str(saved), "-q"]) == 0
    a, b = Motion.load(tmp_path / "f.npz"), Motion.load(tmp_path / "cm.npz")
    assert _angles_deg(a.poses, b.poses).max() < 1e-3 and np.abs(a.trans - b.trans).max() < 1e-5


def test_predict_render_view_and_export_take_a_studio_bvh(tmp_path, written, capsys):
    file = written / "cc4_messy.bvh"
    assert _run(["predict", "-i", str(file), "-o", str(tmp_path / "pred.npz"), "--frames", "10"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"retargeted cc4_messy\.bvh \(.*_inferred\): trunk \d+\.\d deg, head height \d+ %", out)
    pred = Motion.load(tmp_path / "pred.npz")
    assert pred.predicted_from is not None and pred.num_frames == pred.predicted_from + 10
    assert _run(["render", str(file), "-o", str(tmp_path / "strip.png"), "--frames", "0:40", "--size", "96"]) == 0
    assert (tmp_path / "strip.png").stat().st_size > 1000
    assert _run(["view", str(file), "--html", str(tmp_path / "page.html"), "--frames", "0:40"]) == 0
    assert "retargeted cc4_messy.bvh" in capsys.readouterr().out and (tmp_path / "page.html").stat().st_size > 1000
    assert _run(["export", str(file), "-o", str(tmp_path / "smpl.bvh")]) == 0
    back = read_bvh(tmp_path / "smpl.bvh")
    assert back.skeleton.joint_names[0] == "pelvis" and back.num_frames == read_bvh(file).num_frames
