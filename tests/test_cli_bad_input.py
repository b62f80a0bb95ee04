"""Bad input through the real ``shapecast`` command: one line on stderr naming the file and the
problem, exit code 2, no traceback, nothing written, the input files untouched.

Every case builds its own small fixture in ``tmp_path``; the table at the bottom lists them.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from shapecast.cli.main import main
from shapecast.data.motion import Motion
from shapecast.data.store import StoreWriter

REPO = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- fixtures (all tiny)


def good_npz(path: Path, frames: int = 60) -> Path:
    rng = np.random.default_rng(0)
    Motion(poses=rng.normal(0, 0.1, (frames, 72)), trans=np.zeros((frames, 3)), fps=25.0).save(path)
    return path


def amass_npz(path: Path, frames: int = 20, **override) -> Path:
    """AMASS-style keys; ``override`` replaces (or, with None, drops) a key."""
    data = {
        "poses": np.zeros((frames, 156), np.float32),
        "trans": np.zeros((frames, 3), np.float32),
        "betas": np.zeros(16, np.float32),
        "mocap_framerate": np.float64(120.0),
        "gender": np.str_("female"),
    }
    for key, value in override.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **data)
    return path


def nan_npz(path: Path) -> Path:
    poses = np.zeros((60, 72), np.float32)
    poses[7, 4] = np.nan
    return amass_npz(path, frames=60, poses=poses)


def truncated(src: Path, path: Path, keep: float = 0.5) -> Path:
    data = src.read_bytes()
    path.write_bytes(data[: max(1, int(len(data) * keep))])
    src.unlink()
    return path


def text_table(path: Path, width: int, frames: int = 8, nan_at: tuple[int, int] | None = None) -> Path:
    values = np.random.default_rng(1).normal(0, 0.1, (frames, width))
    if nan_at is not None:
        values[nan_at] = np.nan
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(",".join(f"{v:.5f}" for v in row) for row in values) + "\n")
    return path


def ragged_table(path: Path, width: int) -> Path:
    text_table(path, width, frames=4)
    with path.open("a") as f:
        f.write(",".join(["0.1"] * (width - 5)) + "\n")
    return path


def h36m_folder(root: Path, bad: str) -> Path:
    """A complete Human3.6M layout (every subject x action x sub-action, 2 frames each, so the packer
    warns of nothing) whose first file is bad: ``ragged`` or ``width`` (98 values)."""
    from shapecast.data.formats.h36m import H36M_ACTIONS, H36M_SUBJECTS

    for s in H36M_SUBJECTS:
        for a in H36M_ACTIONS:
            for k in (1, 2):
                text_table(root / s / f"{a}_{k}.txt", 99, frames=2)
    first = root / "S1" / f"{sorted(H36M_ACTIONS)[0]}_1.txt"
    ragged_table(first, 99) if bad == "ragged" else text_table(first, 98)
    return first


def store_h5(path: Path, frames: int = 40) -> Path:
    rng = np.random.default_rng(2)
    with StoreWriter(path, kind="amass", representation="smpl72", fps=25) as w:
        for i, split in enumerate(("train", "test")):
            w.add(
                f"seq{i}",
                rng.normal(0, 0.1, (frames, 72)).astype(np.float32),
                trans=np.zeros((frames, 3)),
                betas=np.zeros(10),
                split=split,
                action="walking",
            )
        w.finish()
    return path


def store_with(path: Path, edit) -> Path:
    """A valid store, then ``edit(h5py.File)`` applied to it."""
    store_h5(path)
    with h5py.File(path, "a") as f:
        edit(f)
    return path


def _nan_first_sequence(f: h5py.File) -> None:
    d = f["sequences/seq0/features"]
    values = d[...]
    values[3, 3] = np.nan
    d[...] = values


def foreign_h5(path: Path) -> Path:
    with h5py.File(path, "w") as f:
        f["images"] = np.zeros((3, 4), np.uint8)
    return path


def thesis_h5(path: Path, drop_betas: bool = False, pose_width: int = 72) -> Path:
    with h5py.File(path, "w") as f:
        for key in range(2):
            g = f.create_group(f"{key:03d}")
            g["pose"] = np.zeros((4, 10, 1, pose_width), np.float32)
            if not drop_betas:
                g["betas"] = np.zeros((4, 10, 1, 10), np.float32)
    return path


BVH_HEAD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
"""


def bvh_truncated_hierarchy(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(BVH_HEAD[: len(BVH_HEAD) // 2])
    return path


def bvh_short_frames(path: Path) -> Path:
    """Says 5 frames, holds 2, the last one cut short."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(BVH_HEAD + "MOTION\nFrames: 5\nFrame Time: 0.0333333\n" + "0 " * 9 + "\n" + "0 " * 4 + "\n")
    return path


def bvh_nan(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        BVH_HEAD + "MOTION\nFrames: 2\nFrame Time: 0.0333333\n" + "0 " * 9 + "\n" + "0 nan " + "0 " * 7 + "\n"
    )
    return path


def amc_without_asf(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\n")
    return path


def garbage(path: Path, data: bytes = b"\x00\x01garbage bytes\xff" * 8) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def config_yaml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def train_config(tmp: Path, store: Path | str, model: str = "zero_velocity") -> Path:
    return config_yaml(
        tmp / "cfg.yaml",
        f"model:\n  name: {model}\ndata:\n  store: {store}\n  past_frames: 10\n  future_frames: 5\n"
        f"optim:\n  iterations: 2\n  batch_size: 2\nrun:\n  out_dir: {tmp / 'out' / 'run'}\n",
    )


def foreign_checkpoint(path: Path) -> Path:
    torch.save({"state_dict": {"w": torch.zeros(2)}}, path)
    return path


def incomplete_checkpoint(path: Path) -> Path:
    """The right format and version, but no weights or settings."""
    from shapecast.forecast.checkpoint import FORMAT, VERSION

    torch.save({"format": FORMAT, "version": VERSION}, path)
    return path


def zip_not_npz(path: Path) -> Path:
    import zipfile

    with zipfile.ZipFile(path, "w") as z:
        z.writestr("readme.txt", "not an array")
    return path


def pickle_with_class(path: Path) -> Path:
    """A pickle that names a class (would run code under plain pickle.load)."""
    import pickle

    path.write_bytes(pickle.dumps({"pose": Path("x")}))
    return path


def code_checkpoint(path: Path) -> Path:
    """A pickle that would run code when loaded without weights_only (a class instance)."""
    torch.save({"format": "shapecast-checkpoint", "obj": Path("x")}, path)
    return path


# ---------------------------------------------------------------- the table
# Each case: (id, build(tmp) -> (argv, the file name the error must contain or None)).
# Outputs go to tmp/out/, which must stay empty.


def _o(tmp: Path, name: str) -> str:
    return str(tmp / "out" / name)


def _convert_with_map(tmp: Path, map_file: Path) -> list[str]:
    """``shapecast convert`` of a real CMU text clip with ``--map map_file``."""
    return [
        "convert",
        str(text_table(tmp / "walking_1.txt", 117)),
        "-o",
        _o(tmp, "x.npz"),
        "-q",
        "--map",
        str(map_file),
    ]


CASES = {
    # info
    "info-missing": lambda t: (["info", str(t / "nope.npz")], "nope.npz"),
    "info-folder": lambda t: (["info", str(t)], t.name),
    "info-empty": lambda t: (["info", str(garbage(t / "empty.npz", b""))], "empty.npz"),
    "info-unknown-format": lambda t: (["info", str(garbage(t / "blob.xyz"))], "blob.xyz"),
    "info-truncated-npz": lambda t: (["info", str(truncated(good_npz(t / "a.npz"), t / "cut.npz"))], "cut.npz"),
    "info-npz-missing-key": lambda t: (["info", str(amass_npz(t / "nokey.npz", poses=None))], "nokey.npz"),
    "info-npz-wrong-shape": lambda t: (
        ["info", str(amass_npz(t / "shape.npz", poses=np.zeros((10, 50))))],
        "shape.npz",
    ),
    "info-npz-nan": lambda t: (["info", str(nan_npz(t / "nan.npz"))], "nan.npz"),
    "info-npz-foreign": lambda t: (
        [
            "info",
            str(
                amass_npz(
                    t / "other.npz",
                    poses=None,
                    trans=None,
                    betas=None,
                    mocap_framerate=None,
                    gender=None,
                    image=np.zeros(3),
                )
            ),
        ],
        "other.npz",
    ),
    "info-zip-not-npz": lambda t: (["info", str(zip_not_npz(t / "z.npz"))], "z.npz"),
    "info-pickle-with-class": lambda t: (["info", str(pickle_with_class(t / "vibe.pkl"))], "vibe.pkl"),
    "info-truncated-h5": lambda t: (["info", str(truncated(store_h5(t / "s.h5"), t / "cut.h5"))], "cut.h5"),
    "info-store-other-version": lambda t: (
        ["info", str(store_with(t / "v2.h5", lambda f: f.attrs.modify("version", 2)))],
        "v2.h5",
    ),
    "info-store-unfinished": lambda t: (
        ["info", str(store_with(t / "u.h5", lambda f: f.__delitem__("splits")))],
        "u.h5",
    ),
    "info-foreign-h5": lambda t: (["info", str(foreign_h5(t / "images.h5"))], "images.h5"),
    "info-thesis-missing-betas": lambda t: (["info", str(thesis_h5(t / "th.h5", drop_betas=True))], "th.h5"),
    "info-h36m-nan": lambda t: (
        ["info", str(text_table(t / "S1" / "walking_1.txt", 99, nan_at=(3, 10)))],
        "walking_1.txt",
    ),
    "info-h36m-ragged": lambda t: (["info", str(ragged_table(t / "S1" / "walking_1.txt", 99))], "walking_1.txt"),
    "info-cmu-ragged": lambda t: (["info", str(ragged_table(t / "walking_1.txt", 117))], "walking_1.txt"),
    "info-bvh-truncated": lambda t: (["info", str(bvh_truncated_hierarchy(t / "cut.bvh"))], "cut.bvh"),
    "info-bvh-short-frames": lambda t: (["info", str(bvh_short_frames(t / "short.bvh"))], "short.bvh"),
    "info-bvh-nan": lambda t: (["info", str(bvh_nan(t / "nan.bvh"))], "nan.bvh"),
    "info-amc-no-asf": lambda t: (["info", str(amc_without_asf(t / "01_01.amc"))], "01_01.amc"),
    # pack
    "pack-unknown-kind": lambda t: (["pack", "nosuchkind", str(t), "-o", _o(t, "x.h5")], None),
    "pack-missing-source": lambda t: (["pack", "amass", str(t / "nodir"), "-o", _o(t, "x.h5")], "nodir"),
    "pack-bad-fps": lambda t: (
        ["pack", "amass", str(t / "amass"), "-o", _o(t, "x.h5"), "--fps", "0"],
        (amass_npz(t / "amass" / "a.npz"), None)[1],
    ),
    "pack-output-is-source": lambda t: (
        ["pack", "thesis", str(thesis_h5(t / "th.h5")), "-o", str(t / "th.h5"), "-q"],
        "th.h5",
    ),
    "pack-amass-empty-folder": lambda t: (
        (t / "amass").mkdir(),
        ["pack", "amass", str(t / "amass"), "-o", _o(t, "x.h5")],
        "amass",
    )[1:],
    "pack-amass-truncated": lambda t: (
        ["pack", "amass", str(t / "amass"), "-o", _o(t, "x.h5"), "-q"],
        truncated(amass_npz(t / "amass" / "CMU" / "01" / "a.npz"), t / "amass" / "CMU" / "01" / "cut.npz").name,
    ),
    "pack-amass-nan": lambda t: (
        ["pack", "amass", str(t / "amass"), "-o", _o(t, "x.h5"), "-q"],
        (amass_npz(t / "amass" / "CMU" / "01" / "a_ok.npz"), nan_npz(t / "amass" / "CMU" / "01" / "z_nan.npz"))[1].name,
    ),
    "pack-h36m-ragged": lambda t: (
        ["pack", "h36m", str(t / "h36m"), "-o", _o(t, "x.h5"), "-q"],
        h36m_folder(t / "h36m", "ragged").name,
    ),
    "pack-h36m-wrong-width": lambda t: (
        ["pack", "h36m", str(t / "h36m"), "-o", _o(t, "x.h5"), "-q"],
        h36m_folder(t / "h36m", "width").name,
    ),
    "pack-h36m-one-file-nan": lambda t: (
        ["pack", "h36m", str(text_table(t / "S1" / "walking_1.txt", 99, nan_at=(1, 3))), "-o", _o(t, "x.h5"), "-q"],
        "walking_1.txt",
    ),
    "pack-cmu-nan": lambda t: (
        ["pack", "cmu", str(t / "cmu"), "-o", _o(t, "x.h5"), "-q"],
        (
            text_table(t / "cmu" / "train" / "jumping" / "jumping_1.txt", 117),
            text_table(t / "cmu" / "train" / "walking" / "walking_1.txt", 117, nan_at=(2, 5)),
        )[1].name,
    ),
    "pack-thesis-foreign": lambda t: (
        ["pack", "thesis", str(foreign_h5(t / "images.h5")), "-o", _o(t, "x.h5"), "-q"],
        "images.h5",
    ),
    "pack-thesis-wrong-shape": lambda t: (
        ["pack", "thesis", str(thesis_h5(t / "th.h5", pose_width=70)), "-o", _o(t, "x.h5"), "-q"],
        "th.h5",
    ),
    "pack-bvh-truncated": lambda t: (
        ["pack", "bvh", str(t / "bvh"), "-o", _o(t, "x.h5"), "-q"],
        bvh_truncated_hierarchy(t / "bvh" / "cut.bvh").name,
    ),
    # convert
    "convert-missing": lambda t: (["convert", str(t / "nope.bvh"), "-o", _o(t, "x.npz"), "-q"], "nope.bvh"),
    "convert-truncated-bvh": lambda t: (
        ["convert", str(bvh_short_frames(t / "short.bvh")), "-o", _o(t, "x.npz"), "-q"],
        "short.bvh",
    ),
    "convert-output-is-input": lambda t: (
        ["convert", str(bvh_nan(t / "a.bvh")), "-o", str(t / "a.bvh"), "-q"],
        "a.bvh",
    ),
    "convert-not-mocap": lambda t: (["convert", str(good_npz(t / "smpl.npz")), "-o", _o(t, "x.npz"), "-q"], "smpl.npz"),
    "convert-amc-no-asf": lambda t: (
        ["convert", str(amc_without_asf(t / "01_01.amc")), "-o", _o(t, "x.npz"), "-q"],
        "01_01.amc",
    ),
    "convert-map-bad-yaml": lambda t: (
        _convert_with_map(t, config_yaml(t / "map.yaml", "pelvis: [unclosed\n")),
        "map.yaml",
    ),
    "convert-map-not-a-map": lambda t: (
        _convert_with_map(t, config_yaml(t / "map.yaml", "pelvis: hips\n")),
        "map.yaml",
    ),
    "convert-map-missing-joint": lambda t: (
        _convert_with_map(t, config_yaml(t / "map.yaml", "base: cmu38\njoints:\n  left_knee: no_such_joint\n")),
        "map.yaml",
    ),
    "convert-map-not-smpl": lambda t: (
        _convert_with_map(t, config_yaml(t / "map.yaml", "base: cmu38\njoints:\n  tail: hips\n")),
        "map.yaml",
    ),
    "convert-map-missing-file": lambda t: (
        _convert_with_map(t, t / "nomap.yaml"),
        "nomap.yaml",
    ),
    # build-sample
    "build-sample-missing-source": lambda t: (
        ["build-sample", "--source", str(t / "nodir"), "-o", _o(t, "s.h5"), "-q"],
        "nodir",
    ),
    "build-sample-empty-source": lambda t: (
        (t / "cmu").mkdir(),
        ["build-sample", "--source", str(t / "cmu"), "-o", _o(t, "s.h5"), "-q"],
        "cmu",
    )[1:],
    "build-sample-bad-file": lambda t: (
        ["build-sample", "--source", str(t / "cmu"), "-o", _o(t, "s.h5"), "-q"],
        ragged_table(t / "cmu" / "train" / "walking" / "walking_1.txt", 117).name,
    ),
    # train
    "train-missing-config": lambda t: (["train", "--config", str(t / "nocfg.yaml")], "nocfg.yaml"),
    "train-bad-yaml": lambda t: (
        ["train", "--config", str(config_yaml(t / "cfg.yaml", "model: {name: dct_mlp\n  data: [\n"))],
        "cfg.yaml",
    ),
    "train-not-mapping": lambda t: (
        ["train", "--config", str(config_yaml(t / "cfg.yaml", "- just\n- a list\n"))],
        "cfg.yaml",
    ),
    "train-binary-config": lambda t: (["train", "--config", str(garbage(t / "cfg.yaml"))], "cfg.yaml"),
    "train-unknown-model": lambda t: (
        ["train", "--config", str(train_config(t, store_h5(t / "s.h5"), model="no_such_model"))],
        "cfg.yaml",
    ),
    "train-bad-set-key": lambda t: (
        ["train", "--config", str(train_config(t, store_h5(t / "s.h5"))), "--set", "optim.no_such_key=3"],
        "cfg.yaml",
    ),
    "train-bad-set-syntax": lambda t: (
        ["train", "--config", str(train_config(t, store_h5(t / "s.h5"))), "--set", "optim.lr"],
        "cfg.yaml",
    ),
    "train-bad-set-value": lambda t: (
        [
            "train",
            "--config",
            str(train_config(t, store_h5(t / "s.h5"), model="dct_mlp")),
            "--set",
            "optim.iterations=many",
        ],
        "cfg.yaml",
    ),
    "train-bad-set-lr": lambda t: (
        ["train", "--config", str(train_config(t, store_h5(t / "s.h5"), model="dct_mlp")), "--set", "optim.lr=fast"],
        "cfg.yaml",
    ),
    "train-untrainable-model": lambda t: (
        ["train", "--config", str(train_config(t, store_h5(t / "s.h5"), model="zero_velocity"))],
        "cfg.yaml",
    ),
    "train-bad-model-setting": lambda t: (
        [
            "train",
            "--config",
            str(train_config(t, store_h5(t / "s.h5"), model="dct_mlp")),
            "--set",
            "model.no_such_setting=1",
        ],
        "cfg.yaml",
    ),
    "train-data-missing": lambda t: (["train", "--config", str(train_config(t, t / "nostore.h5"))], "nostore.h5"),
    "train-data-foreign": lambda t: (
        ["train", "--config", str(train_config(t, foreign_h5(t / "images.h5")))],
        "images.h5",
    ),
    "train-sequences-too-short": lambda t: (
        ["train", "--config", str(train_config(t, store_h5(t / "s.h5", frames=8)))],
        "s.h5",
    ),
    # predict
    "predict-missing-input": lambda t: (
        ["predict", "-i", str(t / "nope.npz"), "-o", _o(t, "p.npz"), "-m", "zero_velocity"],
        "nope.npz",
    ),
    "predict-nan-input": lambda t: (
        ["predict", "-i", str(nan_npz(t / "nan.npz")), "-o", _o(t, "p.npz"), "-m", "zero_velocity"],
        "nan.npz",
    ),
    "predict-wrong-shape": lambda t: (
        ["predict", "-i", str(amass_npz(t / "shape.npz", poses=np.zeros((60, 70)))), "-o", _o(t, "p.npz")],
        "shape.npz",
    ),
    "predict-too-short": lambda t: (
        ["predict", "-i", str(good_npz(t / "short.npz", frames=10)), "-o", _o(t, "p.npz")],
        "short.npz",
    ),
    "predict-missing-checkpoint": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "-c", str(t / "no.pt")],
        "no.pt",
    ),
    "predict-corrupt-checkpoint": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "-c", str(garbage(t / "bad.pt"))],
        "bad.pt",
    ),
    "predict-truncated-checkpoint": lambda t: (
        [
            "predict",
            "-i",
            str(good_npz(t / "m.npz")),
            "-o",
            _o(t, "p.npz"),
            "-c",
            str(truncated(foreign_checkpoint(t / "f.pt"), t / "cut.pt")),
        ],
        "cut.pt",
    ),
    "predict-empty-checkpoint": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "-c", str(garbage(t / "e.pt", b""))],
        "e.pt",
    ),
    "predict-npz-as-checkpoint": lambda t: (
        [
            "predict",
            "-i",
            str(good_npz(t / "m.npz")),
            "-o",
            _o(t, "p.npz"),
            "-c",
            str(good_npz(t / "x.npz").rename(t / "x.pt")),
        ],
        "x.pt",
    ),
    "predict-incomplete-checkpoint": lambda t: (
        [
            "predict",
            "-i",
            str(good_npz(t / "m.npz")),
            "-o",
            _o(t, "p.npz"),
            "-c",
            str(incomplete_checkpoint(t / "i.pt")),
        ],
        "i.pt",
    ),
    "predict-foreign-checkpoint": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "-c", str(foreign_checkpoint(t / "f.pt"))],
        "f.pt",
    ),
    "predict-code-checkpoint": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "-c", str(code_checkpoint(t / "c.pt"))],
        "c.pt",
    ),
    "predict-store-nan-sequence": lambda t: (
        [
            "predict",
            "-i",
            str(store_with(t / "s.h5", _nan_first_sequence)),
            "--sequence",
            "seq0",
            "-o",
            _o(t, "p.npz"),
            "-m",
            "zero_velocity",
        ],
        "s.h5",
    ),
    "predict-store-no-sequence": lambda t: (
        ["predict", "-i", str(store_h5(t / "s.h5")), "-o", _o(t, "p.npz"), "-m", "zero_velocity"],
        "s.h5",
    ),
    "predict-output-is-input": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", str(t / "m.npz"), "-m", "zero_velocity"],
        "m.npz",
    ),
    "predict-bad-render-suffix": lambda t: (
        [
            "predict",
            "-i",
            str(good_npz(t / "m.npz")),
            "-o",
            _o(t, "p.npz"),
            "-m",
            "zero_velocity",
            "--render",
            _o(t, "r.xyz"),
        ],
        "r.xyz",
    ),
    "predict-unknown-device": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "--device", "tpu"],
        None,
    ),
    "predict-unknown-model": lambda t: (
        ["predict", "-i", str(good_npz(t / "m.npz")), "-o", _o(t, "p.npz"), "-m", "no_such_model"],
        None,
    ),
    "predict-wrong-representation": lambda t: (
        ["predict", "-i", str(text_table(t / "S1" / "walking_1.txt", 99, frames=60)), "-o", _o(t, "p.npz")],
        "walking_1.txt",
    ),
    # evaluate
    "evaluate-missing-data": lambda t: (
        ["evaluate", "-d", str(t / "nostore.h5"), "-m", "zero_velocity", "-o", _o(t, "res"), "--renders", "0"],
        "nostore.h5",
    ),
    "evaluate-foreign-h5": lambda t: (
        [
            "evaluate",
            "-d",
            str(foreign_h5(t / "images.h5")),
            "-m",
            "zero_velocity",
            "-o",
            _o(t, "res"),
            "--renders",
            "0",
        ],
        "images.h5",
    ),
    "evaluate-not-h5": lambda t: (
        ["evaluate", "-d", str(good_npz(t / "m.npz")), "-m", "zero_velocity", "-o", _o(t, "res"), "--renders", "0"],
        "m.npz",
    ),
    "evaluate-unknown-protocol": lambda t: (
        [
            "evaluate",
            "-d",
            str(store_h5(t / "s.h5")),
            "-m",
            "zero_velocity",
            "-p",
            "no_such_protocol",
            "-o",
            _o(t, "res"),
            "--renders",
            "0",
        ],
        None,
    ),
    "evaluate-bad-horizons": lambda t: (
        [
            "evaluate",
            "-d",
            str(store_h5(t / "s.h5")),
            "-m",
            "zero_velocity",
            "--horizons",
            "80,soon",
            "-o",
            _o(t, "res"),
            "--renders",
            "0",
        ],
        None,
    ),
    "evaluate-too-short": lambda t: (
        [
            "evaluate",
            "-d",
            str(store_h5(t / "s.h5", frames=8)),
            "-m",
            "zero_velocity",
            "-p",
            "all",
            "-o",
            _o(t, "res"),
            "--renders",
            "0",
        ],
        "s.h5",
    ),
    "evaluate-corrupt-checkpoint": lambda t: (
        [
            "evaluate",
            "-d",
            str(store_h5(t / "s.h5")),
            "-c",
            str(garbage(t / "bad.pt")),
            "-o",
            _o(t, "res"),
            "--renders",
            "0",
        ],
        "bad.pt",
    ),
    # render
    "render-missing": lambda t: (["render", str(t / "nope.npz"), "-o", _o(t, "r.png")], "nope.npz"),
    "render-nan": lambda t: (["render", str(nan_npz(t / "nan.npz")), "-o", _o(t, "r.png")], "nan.npz"),
    "render-bad-compare": lambda t: (
        [
            "render",
            str(good_npz(t / "m.npz")),
            "-c",
            str(garbage(t / "pred.npz", b"PK\x03\x04broken")),
            "-o",
            _o(t, "r.png"),
        ],
        "pred.npz",
    ),
    # build-pose-prior
    "prior-missing-store": lambda t: (
        ["build-pose-prior", "--store", str(t / "nope.h5"), "-o", _o(t, "p.npz")],
        "nope.h5",
    ),
    "prior-not-a-store": lambda t: (
        ["build-pose-prior", "--store", str(garbage(t / "g.h5")), "-o", _o(t, "p.npz")],
        "g.h5",
    ),
    "prior-empty-split": lambda t: (
        ["build-pose-prior", "--store", str(store_h5(t / "s.h5")), "--split", "val", "-o", _o(t, "p.npz")],
        "s.h5",
    ),
    "prior-too-few-frames": lambda t: (
        ["build-pose-prior", "--store", str(store_h5(t / "s.h5")), "-o", _o(t, "p.npz")],
        "s.h5",
    ),
    "prior-nan-poses": lambda t: (
        [
            "build-pose-prior",
            "--store",
            str(store_with(t / "s.h5", _nan_first_sequence)),
            "--components",
            "1",
            "-o",
            _o(t, "p.npz"),
        ],
        "s.h5",
    ),
    "prior-bad-suffix": lambda t: (
        ["build-pose-prior", "--store", str(store_h5(t / "s.h5")), "-o", _o(t, "p.txt")],
        "p.txt",
    ),
    # video
    "video-missing": lambda t: (["video", str(t / "nope.mp4"), "-o", _o(t, "v.mp4")], "nope.mp4"),
    "video-not-a-video": lambda t: (["video", str(garbage(t / "clip.mp4")), "-o", _o(t, "v.mp4")], "clip.mp4"),
}


def _snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_one_line_exit_2(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    (tmp_path / "out").mkdir()
    argv, name = CASES[case](tmp_path)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exc.value.code == 2, f"exit {exc.value.code}, stderr:\n{err}"
    assert "Traceback" not in err
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    if name is not None:
        assert name in lines[0], lines[0]
    assert _snapshot(tmp_path) == before, "files were written or changed"
    assert not any((tmp_path / "out").iterdir()), list((tmp_path / "out").rglob("*"))


def test_subprocess_console_script(tmp_path):
    """The installed entry point itself: the same one line, exit 2, and no warning noise."""
    exe = REPO / ".venv" / "bin" / "shapecast"
    if not exe.exists():
        pytest.skip("no .venv/bin/shapecast")
    bad = amass_npz(tmp_path / "shape.npz", poses=np.zeros((10, 50)))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for argv, name in (
        (["info", str(bad)], "shape.npz"),
        (["predict", "-i", str(bad), "-o", str(tmp_path / "p.npz")], "shape.npz"),
    ):
        proc = subprocess.run([str(exe), *argv], capture_output=True, text=True, env=env, timeout=120)
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert proc.returncode == 2, proc.stderr
        assert len(lines) == 1 and name in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shape.npz"]


def test_genuine_bug_still_shows_traceback(monkeypatch):
    """main() turns only bad input into one line: a programming error must keep its traceback."""
    import shapecast.cli.info as info

    def boom(path):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(info, "detect_format", boom)
    with pytest.raises(ZeroDivisionError):
        main(["info", "whatever.npz"])
