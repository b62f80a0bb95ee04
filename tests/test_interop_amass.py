"""AMASS files from anywhere: ``shapecast pack amass`` of npz files outside the AMASS sub-datasets
(a user's own fits) gives them a split, ``--split all`` puts every sequence in one, and
``shapecast evaluate --split all`` scores a whole store."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixtures_data import write_amass_npz

from shapecast.cli.main import main
from shapecast.data.motion import Motion
from shapecast.data.packing import pack
from shapecast.data.store import Store


def _run(*argv) -> int:
    with pytest.raises(SystemExit) as code:
        main([str(a) for a in argv])
    return code.value.code


def _own_fits(folder, count: int = 3, frames: int = 120) -> None:
    """A user's own SMPL fits (shapecast .npz, 30 fps), in a folder named like no AMASS sub-dataset."""
    rng = np.random.default_rng(0)
    for i in range(count):
        poses = np.cumsum(rng.normal(0, 0.01, (frames, 72)), axis=0)
        Motion(poses=poses, trans=np.cumsum(rng.normal(0, 0.01, (frames, 3)), axis=0), fps=30.0).save(
            folder / f"take{i}.npz"
        )


def test_foreign_npz_join_test_and_split_all_holds_everything(tmp_path):
    root = tmp_path / "amass"
    (root / "my_fits").mkdir(parents=True)
    _own_fits(root / "my_fits")
    write_amass_npz(root / "ACCAD" / "Female1" / "walk_poses.npz", frames=240, fps=120)  # a known sub-dataset: train
    write_amass_npz(
        root / "Transitions_mocap" / "mazen" / "t_poses.npz", frames=60, width=72, fps=60
    )  # AMASS, outside the protocol
    warnings: list[str] = []
    report = pack("amass", root, tmp_path / "d.h5", progress=False, warn=warnings.append)
    assert report.split_sizes == {"train": 1, "test": 3}
    with Store(tmp_path / "d.h5") as s:
        assert s.split("test") == [f"my_fits.take{i}" for i in range(3)] and s.split("train") == [
            "ACCAD.Female1.walk_poses"
        ]
        assert sorted(s.split("all")) == sorted(s.sequence_names()) and len(s) == 5  # "all": the whole store
        assert s.stats_over == "train"
    assert any("no split" in w for w in warnings)  # Transitions_mocap stays out of the benchmark splits

    report = pack("amass", root, tmp_path / "all.h5", split="all", progress=False)
    with Store(tmp_path / "all.h5") as s:
        assert s.splits == {"all": sorted(s.sequence_names())} and s.stats_over == "all"


def test_only_own_fits_pack_without_options_and_evaluate_split_all(tmp_path, capsys):
    _own_fits(tmp_path)
    assert _run("pack", "amass", tmp_path, "-o", tmp_path / "fits.h5", "-q") == 0
    captured = capsys.readouterr()
    assert (
        "splits: test 3" in captured.out and "statistics over all sequences" in captured.err
    )  # no train split to take them from
    with Store(tmp_path / "fits.h5") as s:
        assert s.stats_over == "all"
        frames = [s.num_frames(n) for n in s.sequence_names()]
    assert (
        _run(
            "evaluate",
            "-d",
            tmp_path / "fits.h5",
            "--split",
            "all",
            "-m",
            "zero_velocity",
            "-p",
            "all",
            "--renders",
            "0",
            "-o",
            tmp_path / "ev",
        )
        == 0
    )
    config = json.loads((tmp_path / "ev" / "config.json").read_text())
    stride, window = 5, 75  # protocol all: 50 observed + 25 predicted frames, every 5th start
    assert config["split"] == "all" and config["windows_per_action"] == {
        "": sum((t - window) // stride + 1 for t in frames)
    }
    assert (
        _run(
            "evaluate",
            "-d",
            tmp_path / "fits.h5",
            "--split",
            "val",
            "-m",
            "zero_velocity",
            "--renders",
            "0",
            "-o",
            tmp_path / "ev2",
        )
        == 2
    )
    assert "no split 'val' (has: test)" in capsys.readouterr().err
