"""Packed store round trip, statistics, splits of every kind, atomic writes, the pack CLI."""

import h5py
import numpy as np
import pytest
from fixtures_data import SHARED, write_amass_npz, write_text_table, write_thesis_h5
from test_data_formats import run_cli

from shapecast.data.formats.h36m import H36M_ACTIONS
from shapecast.data.packing import pack
from shapecast.data.store import Store, StoreWriter
from shapecast.errors import InputError


def test_store_round_trip_schema_and_stats(tmp_path):
    rng = np.random.default_rng(0)
    seqs = {f"s{i}": rng.normal(i, 1 + i, (30 + 7 * i, 72)).astype(np.float32) for i in range(4)}
    seqs["s0"][:, 5] = 0.25  # a constant column
    for s in seqs.values():
        s[:, 5] = 0.25
    trans = {k: rng.normal(0, 1, (len(v), 3)).astype(np.float32) for k, v in seqs.items()}
    path = tmp_path / "d.h5"
    with StoreWriter(path, kind="amass", representation="smpl72", fps=25, compression="gzip") as w:
        for i, (name, f) in enumerate(seqs.items()):
            w.add(
                name,
                f,
                trans=trans[name],
                betas=np.full(10, i),
                split="train" if i < 3 else "test",
                subject=f"P{i}",
                action="walk" if i % 2 else "run",
                gender="male",
                source=f"/x/{name}.npz",
            )
        w.finish()
    with h5py.File(path) as f:  # the schema of docs/architecture.md
        assert f.attrs["format"] == "shapecast-store" and f.attrs["version"] == 1
        for key in (
            "kind",
            "representation",
            "skeleton",
            "fps",
            "feature_dim",
            "stats_over",
            "acknowledgement",
            "created_by",
        ):
            assert key in f.attrs
        assert f["sequences/s1/features"].dtype == np.float32 and f["sequences/s1/trans"].shape == (37, 3)
        assert f["sequences/s1/betas"].shape == (10,)
        assert set(f["sequences/s1"].attrs) >= {"subject", "action", "subaction", "gender", "source", "fps"}
        assert f["stats/constant_dims"].dtype == bool
    with Store(path) as s:
        assert (s.fps, s.kind, s.representation, s.feature_dim, s.skeleton_name, s.stats_over) == (
            25.0,
            "amass",
            "smpl72",
            72,
            "smpl24",
            "train",
        )
        assert s.splits == {"train": ["s0", "s1", "s2"], "test": ["s3"]}
        for name, f in seqs.items():
            np.testing.assert_array_equal(s.features(name), f)
            np.testing.assert_array_equal(s.trans(name), trans[name])
        assert s.attrs("s2")["subject"] == "P2" and s.sequence("s1").action == "walk"
        assert sorted(s.actions) == ["run", "walk"] and s.action_index("s1") == s.actions.index("walk")
        train = np.concatenate([seqs[n] for n in ("s0", "s1", "s2")]).astype(np.float64)
        np.testing.assert_allclose(s.mean, train.mean(0), rtol=1e-5, atol=1e-5)
        std = train.std(0)
        assert s.constant_dims[5] and s.constant_dims.sum() == 1
        std[5] = 1.0  # constant columns: std 1, as the benchmark code
        np.testing.assert_allclose(s.std, std, rtol=1e-5)
        m = s.motion("s3")
        assert m.poses.shape == (51, 24, 3) and m.gender == "male" and m.betas[0] == 3
    # stats over all data
    with StoreWriter(tmp_path / "all.h5", kind="amass", representation="smpl72", fps=25) as w:
        for name, f in seqs.items():
            w.add(name, f, split="train" if name != "s3" else "test")
        w.finish(stats_over="all")
    with Store(tmp_path / "all.h5") as s:
        np.testing.assert_allclose(s.mean, np.concatenate(list(seqs.values())).mean(0), rtol=1e-5, atol=1e-5)


def test_writer_is_atomic_and_validates(tmp_path):
    path = tmp_path / "x.h5"
    with pytest.raises(RuntimeError):
        with StoreWriter(path, kind="cmu", representation="cmu117", fps=25) as w:
            w.add("a", np.zeros((4, 117)), split="train")
            raise RuntimeError("interrupted")
    assert not path.exists() and list(tmp_path.iterdir()) == []
    with StoreWriter(path, kind="cmu", representation="cmu117", fps=25) as w:
        with pytest.raises(InputError):
            w.add("b", np.zeros((4, 99)))
        with pytest.raises(InputError):
            w.add("c", np.full((4, 117), np.nan))
        w.add("d", np.zeros((4, 117)))
        with pytest.raises(InputError, match="train"):
            w.finish()  # no train split to compute statistics over
    assert not path.exists()


def test_store_reader_rejects_foreign_files(tmp_path):
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(InputError, match="not a shapecast store"):
        Store(tmp_path / "other.h5")
    (tmp_path / "junk.h5").write_bytes(b"junk")
    with pytest.raises(InputError):
        Store(tmp_path / "junk.h5")


def _h36m_folder(root, subjects=("S1", "S5", "S6", "S7", "S8", "S9", "S11"), frames=41, skip=()):
    i = 0
    for s in subjects:
        for a in H36M_ACTIONS:
            for k in (1, 2):
                if f"{s}/{a}_{k}" in skip:
                    continue
                write_text_table(root / s / f"{a}_{k}.txt", frames, 99, seed=i)
                i += 1
    return root


@pytest.fixture(scope="module")
def h36m_root(tmp_path_factory):
    return _h36m_folder(
        tmp_path_factory.mktemp("h36m"), subjects=("S1", "S5", "S6", "S7", "S8", "S9", "S11"), frames=21
    )


def test_pack_h36m_default_and_mao_splits(h36m_root, tmp_path):
    report = pack("h36m", h36m_root, tmp_path / "h.h5", progress=False)
    assert not report.warnings and report.fps == 25
    with Store(tmp_path / "h.h5") as s:
        assert s.representation == "h36m99" and s.skeleton.num_joints == 32 and s.fps == 25
        subjects = lambda split: {s.attrs(n)["subject"] for n in s.split(split)}  # noqa: E731
        assert subjects("train") == {"S1", "S6", "S7", "S8", "S9", "S11"} and subjects("test") == {"S5"}
        assert "val" not in s.splits and len(s) == 7 * 30
        assert s.actions == list(H36M_ACTIONS)
        # 50 -> 25 Hz keeps every 2nd frame of the raw values (mm translation kept)
        raw = np.loadtxt(h36m_root / "S5" / "walking_1.txt", delimiter=",")
        np.testing.assert_allclose(s.features("S5.walking_1"), raw[::2], rtol=1e-6)
        assert np.array_equal(s.skeleton.parents, s.rep.skeleton().parents)
    pack("h36m", h36m_root, tmp_path / "m.h5", split="mao", stats="all", progress=False)
    with Store(tmp_path / "m.h5") as s:
        assert {s.attrs(n)["subject"] for n in s.split("val")} == {"S11"}
        assert {s.attrs(n)["subject"] for n in s.split("train")} == {"S1", "S6", "S7", "S8", "S9"}
        assert s.stats_over == "all"


def test_pack_partial_h36m_copy_warns_listing_missing_files(tmp_path):
    root = _h36m_folder(tmp_path / "src", subjects=("S1", "S5"), frames=9, skip=("S1/eating_2", "S5/posing_1"))
    warnings = []
    pack("h36m", root, tmp_path / "p.h5", progress=False, warn=warnings.append, compression="lzf")
    text = " ".join(warnings)
    assert "S1/eating_2.txt" in text and "S5/posing_1.txt" in text and "S6/walking_1.txt" in text
    with Store(tmp_path / "p.h5") as s:
        assert len(s) == 58


def test_pack_thesis_amass_and_cli(tmp_path, capsys):
    write_thesis_h5(tmp_path / "thesis.h5", frames=10, keys=[0, 1, 150, 176])
    assert run_cli("pack", "thesis", tmp_path / "thesis.h5", "-o", tmp_path / "t.h5", "--quiet") == 0
    assert "16 sequences" in capsys.readouterr().out
    with Store(tmp_path / "t.h5") as s:
        assert s.fps == 50 and len(s.split("test")) == 4 and len(s.split("train")) == 12
        assert s.attrs("S11.discussion_1.cam2")["camera"] == 2

    root = tmp_path / "amass"
    write_amass_npz(root / "ACCAD" / "Female1" / "walk_poses.npz", frames=240, width=156, fps=120)
    write_amass_npz(root / "BioMotionLab_NTroje" / "rub001" / "jog_poses.npz", frames=100, width=165, fps=100)
    write_amass_npz(root / "Transitions_mocap" / "mazen" / "t_poses.npz", frames=60, width=72, fps=60)
    np.savez(root / "ACCAD" / "Female1" / "shape.npz", betas=np.zeros(16), gender="female")
    warnings = []
    report = pack("amass", root, tmp_path / "a.h5", progress=False, warn=warnings.append)
    assert report.sequences == 3 and any("no split" in w for w in warnings)
    with Store(tmp_path / "a.h5") as s:
        assert s.fps == 25 and s.splits == {
            "train": ["ACCAD.Female1.walk_poses"],
            "test": ["BioMotionLab_NTroje.rub001.jog_poses"],
        }
        # 240 frames at 120 Hz span 239/120 s -> frames at 0, 1/25 .. 1.96 s: 50 (slerp); 100 Hz -> every 4th
        assert (
            s.num_frames("ACCAD.Female1.walk_poses") == 50
            and s.num_frames("BioMotionLab_NTroje.rub001.jog_poses") == 25
        )
        assert s.attrs("BioMotionLab_NTroje.rub001.jog_poses")["dataset"] == "BMLrub"
        assert s.attrs("ACCAD.Female1.walk_poses")["body_model"] == "smplh"
    assert run_cli("info", tmp_path / "a.h5") == 0
    out = capsys.readouterr().out
    assert "split train" in out and "sequences" in out and "frames" in out

    # bad input through the CLI: one line, exit 2, no file written
    assert run_cli("pack", "h36m", tmp_path / "nothing", "-o", tmp_path / "z.h5") == 2
    assert run_cli("pack", "bogus", tmp_path, "-o", tmp_path / "z.h5") == 2
    assert run_cli("pack", "thesis", tmp_path / "thesis.h5", "-o", tmp_path / "z.h5", "--compression", "zip") == 2
    assert "unknown dataset kind" in capsys.readouterr().err
    assert not (tmp_path / "z.h5").exists()


@pytest.mark.skipif(not (SHARED / "data/cmu-li2018").exists(), reason="../shared absent")
def test_pack_real_cmu_folders(tmp_path):
    report = pack("cmu", SHARED / "data/cmu-li2018", tmp_path / "c.h5", fps=30, progress=False)
    with Store(tmp_path / "c.h5") as s:
        assert s.representation == "cmu117" and s.fps == 30 and "mocap.cs.cmu.edu" in s.acknowledgement
        assert all(n.startswith("train.") for n in s.split("train")) and all(
            n.startswith("test.") for n in s.split("test")
        )
        assert {s.attrs(n)["action"] for n in s.split("test")} >= {"walking", "jumping", "soccer"}
        raw = np.loadtxt(SHARED / "data/cmu-li2018/test/running/running_1.txt", delimiter=",")
        np.testing.assert_allclose(s.features("test.running_1"), raw[::4], rtol=1e-6)  # 120 -> 30: every 4th
    assert report.frames < report.source_frames


def test_pack_kind_registry_plugs_in_new_kinds(tmp_path):
    from shapecast.data import packing
    from shapecast.data.formats import read_cmu_txt
    from shapecast.data.packing import PackItem, PackKind, register_pack_kind

    for i in range(3):
        write_text_table(tmp_path / "src" / f"clip_{i}.txt", 12, 117, seed=i)
    kind = PackKind(
        "toy",
        "cmu117",
        "test kind",
        lambda src, warn: sorted(src.glob("*.txt")),
        lambda path, src, warn: iter([PackItem(path.stem, read_cmu_txt(path), {"tag": "x"})]),
        {"default": lambda item: "test" if item.name.endswith("2") else "train"},
        default_fps=60.0,
    )
    register_pack_kind(kind)
    try:
        assert "toy" in packing.pack_kinds()
        assert run_cli("pack", "toy", tmp_path / "src", "-o", tmp_path / "toy.h5", "-q") == 0
        with Store(tmp_path / "toy.h5") as s:
            assert s.kind == "toy" and s.fps == 60 and s.splits == {"train": ["clip_0", "clip_1"], "test": ["clip_2"]}
            assert s.num_frames("clip_0") == 6 and s.attrs("clip_1")["tag"] == "x"
    finally:
        packing._KINDS.pop("toy")
