"""The issue's targets on the real CMU files of ../shared, and the bundled sample dataset."""

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from shapecast.data.formats.asfamc import read_asf_amc
from shapecast.data.formats.bvh import read_bvh
from shapecast.data.motion import Motion
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.retarget.core import Retargeter, apply_map_unit, canonical_smpl_poses, resolve_map, retarget
from shapecast.retarget.report import check_targets, quality_report
from shapecast.retarget.sources import read_rig
from shapecast.sample_data import CMU_SMPL

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared data not present")


def _report(path: Path, frames: int | None = None) -> dict:
    rig = read_rig(path)
    if frames is not None:
        rig = rig.slice(0, frames)
    rig, result = retarget(rig)
    return quality_report(rig, result)


@needs_shared
@pytest.mark.parametrize(
    "rel, map_name",
    [
        ("cmu-li2018/test/walking/walking_1.txt", "cmu38"),
        ("cmu-li2018/test/soccer/soccer_1.txt", "cmu38"),
        ("cmu-asfamc/11_01.amc", "cmu_asf"),
        ("cmu-bvh/01_01.bvh", "cmu_bvh30"),
        ("cmu-bvh/131_02.bvh", "cmu_bvh30b"),
    ],
)
def test_targets_on_shared_cmu_files(rel, map_name):
    report = _report(SHARED / rel, frames=900)
    assert report["joint_map"] == map_name
    assert check_targets(report) == []
    assert 1.3 < report["head_height_converted_m"] < 1.7  # a standing SMPL body, feet on the floor


@needs_shared
def test_salsa_meets_the_targets_its_hip_angle_is_rig_geometry():
    """The salsa rig's hips sit above its root: a fixed pelvis -> hip angle (no motion error)."""
    report = _report(SHARED / "cmu-bvh/salsa/60_03_scaled.bvh", frames=900)
    assert report["joint_map"] == "salsa42"
    assert check_targets(report) == []
    hips = [b for b in report["bones"] if b["bone"] in ("pelvis->left_hip", "pelvis->right_hip")]
    assert all(
        b["mean_deg"] > 60 and b["mean_deg"] == pytest.approx(b["reference_deg"], abs=1e-3) and b["moving_deg"] < 1e-3
        for b in hips
    )


def _amc_and_bvh_01_01(frames: int | None = None):
    """01_01 converted from its ASF/AMC and from its BVH (which adds a T-pose frame 0)."""
    amc = read_asf_amc(SHARED / "cmu-asfamc/01.asf", SHARED / "cmu-asfamc/01_01.amc")
    bvh = read_bvh(SHARED / "cmu-bvh/01_01.bvh")
    n = min(amc.num_frames, bvh.num_frames - 1) if frames is None else frames
    return retarget(amc.slice(0, n))[1].motion, retarget(bvh.slice(1, n + 1))[1].motion


@needs_shared
def test_amc_and_bvh_of_the_same_clip_agree_at_every_joint():
    """The same take through two rigs lands on the same SMPL pose: median <= 5 deg at every joint."""
    a, b = _amc_and_bvh_01_01()
    ra = rotvec_to_rotmat(torch.as_tensor(a.poses, dtype=torch.float64))
    rb = rotvec_to_rotmat(torch.as_tensor(b.poses, dtype=torch.float64))
    angle = torch.rad2deg(
        torch.arccos((((ra.transpose(-1, -2) @ rb).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
    )
    assert angle.median(dim=0).values.max() <= 5.0
    assert np.abs(a.trans - b.trans).max() < 1e-3


@pytest.mark.skipif(not CMU_SMPL.is_file(), reason="sample dataset not built")
def test_sample_dataset_contract():
    with h5py.File(CMU_SMPL) as f:
        a = f.attrs
        assert (a["format"], a["representation"], a["skeleton"], float(a["fps"])) == (
            "shapecast-store",
            "smpl72",
            "smpl24",
            25.0,
        )
        assert "mocap.cs.cmu.edu" in a["acknowledgement"] and "NSF EIA-0196217" in a["acknowledgement"]
        assert set(f["splits"]) == {"train", "test"}
        actions = {f["sequences"][n].attrs["action"] for n in f["sequences"]}
        assert actions == {
            "basketball",
            "basketball_signal",
            "directing_traffic",
            "jumping",
            "running",
            "salsa",
            "soccer",
            "walking",
            "washwindow",
        }
        groups = {f["sequences"][n].attrs["source_group"] for n in f["sequences"]}
        assert groups == {"li2018", "asfamc", "bvh131", "salsa"}
        test = set(f["splits"]["test"].asstr())
        assert test and all(
            f["sequences"][n].attrs["source_group"] == "li2018" for n in test
        )  # li2018 test kept for evaluation
        walking = [n for n in f["sequences"] if f["sequences"][n].attrs["action"] == "walking"]
        poses = np.concatenate([f["sequences"][n]["features"][()] for n in walking]).reshape(-1, 24, 3)
        for joint in (
            3,
            6,
            9,
        ):  # spine1-3 stay near zero while walking, as in real SMPL fits (the rig zig-zag gave -0.52 / +0.75 rad)
            assert np.abs(poses[:, joint].mean(0)).max() < 0.05
        for name in list(f["sequences"])[:10]:
            g = f["sequences"][name]
            assert (
                g["features"].shape[1] == 72
                and g["trans"].shape == (g["features"].shape[0], 3)
                and g["betas"].shape == (10,)
            )
    assert CMU_SMPL.stat().st_size <= 20 * 2**20


@needs_shared
@pytest.mark.skipif(not CMU_SMPL.is_file(), reason="sample dataset not built")
def test_sample_dataset_rebuilds_identically(tmp_path):
    from shapecast.retarget.sample import build_sample

    out = tmp_path / "rebuilt.h5"
    build_sample(SHARED / "cmu-li2018", out, progress=False)
    with h5py.File(CMU_SMPL) as old, h5py.File(out) as new:
        assert sorted(old["sequences"]) == sorted(new["sequences"])
        for split in old["splits"]:
            assert list(old["splits"][split].asstr()) == list(new["splits"][split].asstr())
        for name in old["sequences"]:
            for key in ("features", "trans", "betas"):
                np.testing.assert_allclose(
                    new["sequences"][name][key][()], old["sequences"][name][key][()], atol=1e-5, err_msg=f"{name}/{key}"
                )
        for key in ("mean", "std"):
            np.testing.assert_allclose(new["stats"][key][()], old["stats"][key][()], atol=1e-5)


@needs_shared
def test_pack_bvh_kind_retargets_a_folder(tmp_path):
    import shutil

    import shapecast.retarget.pack  # noqa: F401  (registers the bvh kind)
    from shapecast.data.packing import pack
    from shapecast.data.store import Store

    (tmp_path / "src" / "test" / "kick").mkdir(parents=True)
    for name in ("11.asf", "11_01.amc"):
        shutil.copy(SHARED / "cmu-asfamc" / name, tmp_path / "src" / "test" / "kick" / name)
    pack("bvh", tmp_path / "src", tmp_path / "out.h5", fps=25.0, stats="all", progress=False)
    with Store(tmp_path / "out.h5") as store:
        assert store.kind == "bvh" and store.representation == "smpl72" and store.fps == 25.0
        assert store.splits == {"test": ["test.kick.11_01"]}
        attrs = store.attrs("test.kick.11_01")
        assert attrs["action"] == "kick" and attrs["joint_map"] == "cmu_asf" and attrs["retarget_limb_mean_deg"] < 1e-3
        assert store.features("test.kick.11_01").shape == (125, 72)


@needs_shared
@pytest.mark.parametrize(
    "rel", ["cmu-bvh/01_01.bvh", "cmu-bvh/131_01.bvh", "cmu-bvh/salsa/60_01_scaled.bvh", "cmu-asfamc/11_01.amc"]
)
def test_round_trip_on_the_real_rigs(rel):
    """Canonical SMPL -> each shared rig -> SMPL is the identity (``to_rig`` inverts the conversion
    by the rest reference: these rigs' rest poses stand upright)."""
    rig = read_rig(SHARED / rel).slice(0, 2)
    jm = resolve_map(rig, None)
    rig = apply_map_unit(rig, jm)
    rt = Retargeter(rig.skeleton, jm, rig.up_axis, reference="rest")
    poses = canonical_smpl_poses(np.random.default_rng(3).normal(size=(6, 24, 3)).astype(np.float32) * 0.5)
    trans = np.random.default_rng(4).normal(size=(6, 3)).astype(np.float32)
    back = rt(rt.to_rig(Motion(poses=poses, trans=trans, fps=120.0)), fit_ground=False).motion
    a = rotvec_to_rotmat(torch.as_tensor(poses, dtype=torch.float64))
    b = rotvec_to_rotmat(torch.as_tensor(back.poses, dtype=torch.float64))
    angle = torch.arccos((((a.transpose(-1, -2) @ b).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
    assert angle.max() < 1e-4
    assert np.abs(back.trans - trans).max() < 1e-5
