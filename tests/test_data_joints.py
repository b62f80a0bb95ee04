"""Joint-position representations (h36m_joints66, cmu_joints75): packing equals an independent FK of
the exponential-map files, the store and its skeleton, normalisation, augmentation, training and
evaluation on them, and the siMLPe config."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from test_eval_h36m import _write_h36m_tree

from shapecast.body.skeletons import CMU_MAO_PREDICTED, CMU_UNIT_M, H36M_MAO_PREDICTED, h36m_skeleton
from shapecast.data.representation import get_representation
from shapecast.data.store import Store

REPO = Path(__file__).resolve().parents[1]
CMU = REPO.parent / "shared" / "data" / "cmu-li2018"
# Mao et al.'s CMU 3D code leaves these joints out of the 38 (root, hips, lowerback and the joints
# at their parent's position), written out here apart from the package's constant.
CMU_IGNORED = (0, 1, 2, 7, 8, 13, 16, 20, 29, 24, 27, 33, 36)


def _rowvec_fk(frame: np.ndarray, parents, offsets: np.ndarray, keep_root_rotation: bool = False) -> np.ndarray:
    """One frame of an exp-map file -> (J, 3) joint positions in the offsets' unit, translation
    zeroed (and the global rotation, unless ``keep_root_rotation``), composed as the files are
    written: p = offset @ R_parent + p_parent."""
    frame = frame.copy()
    frame[0 : 3 if keep_root_rotation else 6] = 0
    rot, pos = [None] * len(parents), np.zeros((len(parents), 3))
    for j, p in enumerate(parents):
        r_local = Rotation.from_rotvec(frame[3 + 3 * j : 6 + 3 * j]).as_matrix()
        if p < 0:
            rot[j], pos[j] = r_local, offsets[j]
        else:
            rot[j] = r_local @ rot[p]
            pos[j] = offsets[j] @ rot[p] + pos[p]
    return pos


def _copy_cmu(dst: Path, files: dict[str, list[str]]) -> Path:
    for folder, names in files.items():
        (dst / folder).mkdir(parents=True, exist_ok=True)
        for name in names:
            shutil.copy(CMU / folder / name, dst / folder / name)
    return dst


needs_cmu = pytest.mark.skipif(
    not (CMU / "test" / "jumping" / "jumping_1.txt").exists(), reason="needs ../shared/data/cmu-li2018"
)


def test_pack_h36m_joints_equals_fk_of_the_files(tmp_path, run_cli):
    data = _write_h36m_tree(tmp_path / "h36m")
    store = tmp_path / "joints.h5"
    code, output = run_cli(
        ["pack", "h36m", tmp_path / "h36m", "-o", store, "--split", "mao", "--representation", "joints", "-q"]
    )
    assert code == 0, output
    assert "h36m_joints66" in output
    skel = h36m_skeleton()
    offsets_mm = skel.offsets_m * 1000
    with Store(store) as s:
        assert (s.representation, s.skeleton_name, s.feature_dim, s.fps) == ("h36m_joints66", "h36m22", 66, 25.0)
        assert s.splits["test"] == ["S5.eating_1", "S5.eating_2", "S5.walking_1", "S5.walking_2"]
        assert s.skeleton.joint_names == tuple(skel.joint_names[j] for j in H36M_MAO_PREDICTED)
        for (subject, action, sub), x in data.items():
            got = s.features(f"{subject}.{action}_{sub}")
            even = x[::2]
            assert got.shape == (len(even), 66) and got.dtype == np.float32
            for t in (0, 7, len(even) - 1):
                ref = _rowvec_fk(even[t], skel.parents, offsets_mm)[list(H36M_MAO_PREDICTED)].reshape(-1)
                np.testing.assert_allclose(got[t], ref, atol=2e-3)  # mm, float32 storage


@needs_cmu
def test_pack_cmu_joints_equals_fk_of_the_real_files(tmp_path, run_cli):
    src = _copy_cmu(
        tmp_path / "cmu",
        {
            "train/jumping": ["jumping_1.txt"],
            "test/jumping": ["jumping_1.txt"],
            "test/walking_extra": ["walking_10.txt"],
        },
    )
    store = tmp_path / "cmu_joints.h5"
    code, output = run_cli(["pack", "cmu", src, "-o", store, "--representation", "joints", "-q"])
    assert code == 0, output
    meta = json.loads((CMU / "skeleton.json").read_text())
    offsets_mm = np.asarray(meta["offset"], np.float64) * CMU_UNIT_M * 1000
    kept = [j for j in range(38) if j not in CMU_IGNORED]
    assert tuple(kept) == CMU_MAO_PREDICTED and len(kept) == 25
    with Store(store) as s:
        assert (s.representation, s.skeleton_name, s.feature_dim, s.fps) == ("cmu_joints75", "cmu25", 75, 120.0)
        for name, path in (
            ("test.jumping_1", "test/jumping/jumping_1.txt"),
            ("test.walking_10", "test/walking_extra/walking_10.txt"),
        ):
            x = np.loadtxt(CMU / path, delimiter=",")
            got = s.features(name)
            assert got.shape == (len(x), 75)
            for t in (0, 1, len(x) // 2, len(x) - 1):
                ref = _rowvec_fk(x[t], meta["parent"], offsets_mm)[kept].reshape(-1)
                np.testing.assert_allclose(got[t], ref, atol=2e-3)


@needs_cmu
def test_joints_at_another_rate_come_from_resampled_rotations(tmp_path, run_cli):
    """120 -> 25 fps is no whole ratio: the rotations are interpolated on SO(3) first, then FK."""
    src = _copy_cmu(tmp_path / "cmu", {"train/jumping": ["jumping_1.txt"], "test/jumping": ["jumping_1.txt"]})
    for rep, path in (("default", tmp_path / "rot.h5"), ("joints", tmp_path / "pos.h5")):
        code, output = run_cli(["pack", "cmu", src, "-o", path, "--fps", "25", "--representation", rep, "-q"])
        assert code == 0, output
    with Store(tmp_path / "rot.h5") as rot, Store(tmp_path / "pos.h5") as pos:
        for name in rot.sequence_names():
            expected = (
                get_representation("cmu_joints75")
                .from_source(torch.as_tensor(rot.features(name), dtype=torch.float64))
                .numpy()
            )
            np.testing.assert_allclose(pos.features(name), expected, atol=2e-3)


def test_joint_representations_metadata():
    for name, source, dim, skeleton, joints in (
        ("h36m_joints66", "h36m99", 66, "h36m22", H36M_MAO_PREDICTED),
        ("cmu_joints75", "cmu117", 75, "cmu25", CMU_MAO_PREDICTED),
    ):
        rep = get_representation(name)
        assert (rep.dim, rep.num_joints, rep.source, rep.skeleton_name, rep.source_joints) == (
            dim,
            dim // 3,
            source,
            skeleton,
            joints,
        )
        assert (
            rep.is_positions
            and rep.rotation_dims == ()
            and rep.translation_dims == ()
            and rep.root_orientation_dims == ()
        )
        sk = rep.skeleton()
        src = get_representation(source).skeleton()
        np.testing.assert_allclose(sk.rest_positions_m(), src.rest_positions_m()[list(joints)], atol=1e-12)
        assert all(p < j for j, p in enumerate(sk.parents))
        with pytest.raises(ValueError, match="positions"):
            rep.features_to_rotvecs(torch.zeros(dim))
    # The H3.6M shoulders hang from the neck, their dropped twins' position, not from the spine.
    h22 = get_representation("h36m_joints66").skeleton()
    assert h22.joint_names[h22.parents[h22.index("LeftArm")]] == "Neck"


def test_full_joints_fill_in_as_the_protocols():
    """Positions filled back to all 32 joints equal the FK of the exp-map features (root zeroed)."""
    rng = np.random.default_rng(3)
    x = torch.as_tensor(rng.normal(0, 0.5, (6, 99)))
    rot, pos = get_representation("h36m99"), get_representation("h36m_joints66")
    full = pos.full_joints_m(pos.from_source(x))
    np.testing.assert_allclose(full.numpy(), rot.full_joints_m(x).numpy(), atol=1e-12)
    assert full.shape == (6, 32, 3)


def test_floored_std_of_positions_shares_one_scale_per_joint():
    from shapecast.data.windows import floored_std

    rep = get_representation("h36m_joints66")
    std = torch.linspace(1.0, 200.0, 66)  # mm
    out = floored_std(std, rep, 0.05)  # floor in metres: 50 mm
    per_joint = std.reshape(22, 3).square().mean(-1).sqrt().clamp(min=50.0)
    torch.testing.assert_close(out, per_joint.repeat_interleave(3))
    assert torch.equal(floored_std(std, rep, 0.0), std)
    assert torch.all(floored_std(std, rep, 1.0) == 1000.0)  # every coordinate on one 1 m scale


def test_mirror_of_positions_is_the_reflection():
    from shapecast.data.augment import mirror_features

    rep = get_representation("h36m_joints66")
    x = rep.from_source(torch.as_tensor(np.random.default_rng(0).normal(0, 0.4, (4, 99))))
    m = mirror_features(x, rep)
    torch.testing.assert_close(mirror_features(m, rep), x)
    names = rep.skeleton().joint_names
    a, b = rep.joints_m(x), rep.joints_m(m)
    i, j = names.index("LeftHand"), names.index("RightHand")
    torch.testing.assert_close(b[..., i, :], a[..., j, :] * torch.tensor([-1.0, 1.0, 1.0], dtype=a.dtype))


def _joint_store(tmp_path: Path, run_cli) -> tuple[Path, Path, dict]:
    data = _write_h36m_tree(tmp_path / "h36m")
    stores = {}
    for rep in ("default", "joints"):
        stores[rep] = tmp_path / f"{rep}.h5"
        code, output = run_cli(["pack", "h36m", tmp_path / "h36m", "-o", stores[rep], "--representation", rep, "-q"])
        assert code == 0, output
    return stores["default"], stores["joints"], data


def test_evaluate_on_joints_store_scores_mpjpe_as_the_expmap_store(tmp_path, run_cli):
    rot, pos, _ = _joint_store(tmp_path, run_cli)
    rows = {}
    for label, store in (("rot", rot), ("pos", pos)):
        out = tmp_path / f"res_{label}"
        code, output = run_cli(
            [
                "evaluate",
                "-m",
                "zero_velocity",
                "-m",
                "constant_velocity",
                "--data",
                store,
                "--protocol",
                "mao256",
                "-o",
                out,
                "--renders",
                "1",
            ]
        )
        assert code == 0, output
        rows[label] = json.loads((out / "results.json").read_text())
    assert {r["metric"] for r in rows["pos"]} == {"mpjpe_mm"}
    mpjpe = {
        label: {(r["model"], r["action"], r["horizon_ms"]): r["value"] for r in rs if r["metric"] == "mpjpe_mm"}
        for label, rs in rows.items()
    }
    assert mpjpe["rot"].keys() == mpjpe["pos"].keys()
    # Zero-velocity predicts the same motion on both (constant velocity extrapolates other values).
    for key, value in mpjpe["rot"].items():
        if key[0] == "zero_velocity":
            assert mpjpe["pos"][key] == pytest.approx(value, rel=1e-4, abs=1e-3), key
    report = (tmp_path / "res_pos" / "report.md").read_text()
    assert (
        "do not apply" in report
        and "## euler" not in report
        and (tmp_path / "res_pos" / "samples" / "walking_0.gif").exists()
    )
    cfg = json.loads((tmp_path / "res_pos" / "config.json").read_text())
    assert cfg["primary_metric"] == "mpjpe_mm" and cfg["metrics"] == ["mpjpe_mm"]
    # Euler protocols on a joint store: MPJPE alone, no angle error pretending to be one.
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "--data",
            pos,
            "--protocol",
            "martinez8",
            "-o",
            tmp_path / "m8",
            "--renders",
            "0",
        ]
    )
    assert code == 0, output
    assert {r["metric"] for r in json.loads((tmp_path / "m8" / "results.json").read_text())} == {"mpjpe_mm"}


@needs_cmu
def test_cmu256_on_a_joints_store_of_the_real_files(tmp_path, run_cli):
    src = _copy_cmu(
        tmp_path / "cmu",
        {"train/jumping": ["jumping_1.txt"], "test/jumping": ["jumping_1.txt"], "test/running": ["running_1.txt"]},
    )
    store = tmp_path / "cmu.h5"
    code, output = run_cli(["pack", "cmu", src, "-o", store, "--fps", "25", "--representation", "joints", "-q"])
    assert code == 0, output
    code, output = run_cli(
        [
            "evaluate",
            "-m",
            "zero_velocity",
            "--data",
            store,
            "--protocol",
            "cmu256",
            "-o",
            tmp_path / "res",
            "--renders",
            "0",
        ]
    )
    assert code == 0, output
    assert "skipping 'running'" in output  # 1.4 s of motion: no 3 s window
    cfg = json.loads((tmp_path / "res" / "config.json").read_text())
    assert cfg["windows_per_action"] == {"jumping": 256}


def test_info_of_a_joints_store(tmp_path, run_cli):
    _, pos, _ = _joint_store(tmp_path, run_cli)
    code, output = run_cli(["info", pos])
    assert code == 0, output
    assert "h36m_joints66" in output and "h36m22" in output and "joint positions" in output


def test_train_on_joints_store_validates_by_mpjpe(tmp_path, run_cli):
    import yaml

    _, pos, _ = _joint_store(tmp_path, run_cli)
    cfg = {
        "model": {"name": "dct_mlp", "num_blocks": 2, "output_frames": 10},
        "data": {
            "store": str(pos),
            "val_split": "test",
            "past_frames": 50,
            "future_frames": 10,
            "std_floor": 1.0,
            "mirror": 0.5,
            "speed": [0.8, 1.25],
        },
        "optim": {"iterations": 2, "batch_size": 4},
        "eval": {"every": 2, "windows": 8, "future_frames": 25},
        "run": {"out_dir": str(tmp_path / "run"), "progress": False},
    }
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    code, output = run_cli(["train", "--config", tmp_path / "c.yaml"])
    assert code == 0, output
    assert "mpjpe_mm_80ms=" in output and "Euler" not in output
    code, output = run_cli(
        [
            "evaluate",
            "-c",
            tmp_path / "run" / "last.pt",
            "--data",
            pos,
            "--protocol",
            "mao256",
            "-o",
            tmp_path / "res",
            "--renders",
            "0",
        ]
    )
    assert code == 0, output


def test_bad_representation_is_one_line_exit_2(tmp_path, run_cli):
    _write_h36m_tree(tmp_path / "h36m")
    code, output = run_cli(
        ["pack", "h36m", tmp_path / "h36m", "-o", tmp_path / "x.h5", "--representation", "quaternions", "-q"]
    )
    assert code == 2 and "has no representation 'quaternions'" in output and "Traceback" not in output
    assert len(output.strip().splitlines()) == 1


def test_simlpe_joints_config_builds_the_published_size():
    from shapecast.models.registry import build_model
    from shapecast.training.config import load_config

    cfg = load_config(REPO / "configs/h36m/simlpe_joints.yaml")
    settings = dict(cfg.model)
    model = build_model(settings.pop("name"), input_dim=66, past_frames=cfg.data.past_frames, **settings)
    params = sum(p.numel() for p in model.parameters())
    assert 135_000 <= params <= 145_000, params  # siMLPe: 0.14M
    assert (cfg.model["num_blocks"], cfg.model["output_frames"], cfg.data.past_frames, cfg.data.time_reversal) == (
        48,
        10,
        50,
        True,
    )
    assert (cfg.optim.lr, cfg.optim.weight_decay, cfg.optim.batch_size, cfg.optim.iterations) == (
        3e-4,
        1e-4,
        256,
        40000,
    )
    assert cfg.schedule.milestones == [30000] and cfg.model["velocity_weight"] > 0 and cfg.eval.future_frames == 25
