"""Damaged real files through the real ``shapecast`` command: BVH, ASF/AMC, CMU exp-map text and an
npz written by ``shapecast convert``, cut short, bytes flipped, blocks zeroed, chunks duplicated,
numbers turned into NaN or huge values, through ``info``, ``convert``, ``predict`` and ``render``.
Every run ends with exit 0 or with the one-line error and exit 2, never with a traceback.

The real files are cropped to their first 300 frames (2.5 s at 120 Hz, enough for the bundled
forecaster's 2 s of input) so that the whole table runs in well under a minute; the mutations come
from a fixed seed.
"""

from __future__ import annotations

import io
import re
import shutil
import struct
import traceback
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from fixtures_data import SHARED

from shapecast.cli.main import main

DATA = SHARED / "data"
FRAMES = 300
NUMBER = re.compile(rb"-?\d+\.\d+(?:e[-+]?\d+)?", re.IGNORECASE)

pytestmark = pytest.mark.skipif(not (DATA / "cmu-bvh").is_dir(), reason="no shared CMU data beside the repository")


# ---------------------------------------------------------------- the real files, cropped


def _crop_bvh(src: Path, dst: Path) -> Path:
    head, motion = src.read_text().split("MOTION", 1)
    lines = motion.strip().splitlines()  # Frames: N, Frame Time: t, then one line per frame
    dst.write_text(head + f"MOTION\nFrames: {FRAMES}\n{lines[1]}\n" + "\n".join(lines[2 : 2 + FRAMES]) + "\n")
    return dst


def _crop_amc(src: Path, dst: Path) -> Path:
    kept = []
    for line in src.read_text().splitlines():
        if line.strip().isdigit() and int(line) > FRAMES:
            break
        kept.append(line)
    dst.write_text("\n".join(kept) + "\n")
    return dst


def _crop_lines(src: Path, dst: Path) -> Path:
    dst.write_text("\n".join(src.read_text().splitlines()[:FRAMES]) + "\n")
    return dst


@pytest.fixture(scope="module")
def originals(tmp_path_factory) -> dict[str, Path]:
    """Format -> the cropped real file (for "asf" the AMC beside the ASF that gets damaged)."""
    root = tmp_path_factory.mktemp("originals")
    bvh = _crop_bvh(DATA / "cmu-bvh" / "131_01.bvh", root / "131_01.bvh")
    amc = _crop_amc(DATA / "cmu-asfamc" / "11_01.amc", root / "11_01.amc")
    shutil.copy(DATA / "cmu-asfamc" / "11.asf", root / "11.asf")
    cmu = _crop_lines(DATA / "cmu-li2018" / "train" / "running" / "running_5.txt", root / "running_5.txt")
    npz = root / "131_01.npz"
    with pytest.raises(SystemExit) as done:  # typer exits, with 0 on success
        main(["convert", str(bvh), "-o", str(npz), "-q"])
    assert done.value.code in (0, None) and npz.is_file()
    return {"bvh": bvh, "amc": amc, "asf": root / "11.asf", "cmu": cmu, "npz": npz}


# ---------------------------------------------------------------- mutations (bytes -> bytes)


def _truncated(data: bytes, rng: np.random.Generator) -> bytes:
    return data[: int(len(data) * rng.uniform(0.2, 0.9))]


def _flipped(data: bytes, rng: np.random.Generator, where: slice = slice(None)) -> bytes:
    out = bytearray(data)
    lo, hi, _ = where.indices(len(data))
    for i in rng.integers(lo, hi, 8):
        out[i] ^= int(rng.integers(1, 256))
    return bytes(out)


def _zeroed(data: bytes, rng: np.random.Generator) -> bytes:
    start = int(rng.integers(0, len(data) - 512))
    return data[:start] + bytes(512) + data[start + 512 :]


def _duplicated(data: bytes, rng: np.random.Generator) -> bytes:
    start = int(rng.integers(0, len(data) - 4096))
    size = int(rng.integers(64, 4096))
    return data[: start + size] + data[start:]


def _numbers(value: bytes):
    def mutate(data: bytes, rng: np.random.Generator) -> bytes:
        spans = [m.span() for m in NUMBER.finditer(data)]
        chosen = sorted((spans[i] for i in rng.choice(len(spans), 5, replace=False)), reverse=True)
        for a, b in chosen:
            data = data[:a] + value + data[b:]
        return data

    return mutate


BINARY = {
    "intact": lambda d, rng: d,  # the control: what the undamaged file gives
    "truncated": _truncated,
    "flipped": _flipped,
    "flipped-head": lambda d, rng: _flipped(d, rng, slice(0, 256)),
    "zeroed": _zeroed,
    "duplicated": _duplicated,
}
TEXT = {**BINARY, "nan": _numbers(b"nan"), "huge": _numbers(b"1e308"), "huge-negative": _numbers(b"-3.4e39")}
MUTATIONS = {"bvh": TEXT, "amc": TEXT, "asf": TEXT, "cmu": TEXT, "npz": BINARY}


def _commands(motion: Path, out: Path) -> dict[str, list[str]]:
    return {
        "info": ["info", str(motion)],
        "convert": ["convert", str(motion), "-o", str(out / "c.npz"), "-q"],
        "predict": ["predict", "-i", str(motion), "-o", str(out / "p.npz")],
        "render": ["render", str(motion), "-o", str(out / "r.png"), "--size", "64", "--antialias", "1"],
    }


def _run(argv: list[str], capsys) -> tuple[int | None, str]:
    """(exit code, stderr) of the in-process command, Python warnings included as the console
    script prints them; exit code None: it raised (its traceback in stderr)."""
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for hidden in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", hidden)  # as Python's default filters hide them
        try:
            main(argv)
            code = 0
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        except Exception:
            code = None
            traceback.print_exc()
    shown = "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno) for w in caught)
    return code, shown + capsys.readouterr().err


@pytest.mark.parametrize("kind", list(MUTATIONS))
def test_damaged_real_files_exit_0_or_2_without_traceback(kind, originals, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    rng = np.random.default_rng(list(MUTATIONS).index(kind))
    source = originals[kind]
    failures = []
    for name, mutate in MUTATIONS[kind].items():
        folder = tmp_path / name
        folder.mkdir()
        for other in source.parent.iterdir():  # the damaged ASF needs its AMC beside it, and so on
            shutil.copy(other, folder / other.name)
        (folder / source.name).write_bytes(mutate(source.read_bytes(), rng))
        motion = folder / (originals["amc"].name if kind == "asf" else source.name)
        out = folder / "out"
        out.mkdir()
        for command, argv in _commands(motion, out).items():
            code, err = _run(argv, capsys)
            lines = [line for line in err.splitlines() if line.strip()]
            if (
                code not in (0, 2)
                or "Traceback" in err
                or (code == 2 and (len(lines) != 1 or not lines[0].startswith("error:")))
            ):
                failures.append(f"{kind} {name} {command}: exit {code}\n{err}")
            elif name == "intact" and command == "info" and code != 0:
                failures.append(f"{kind}: the undamaged file fails: {err}")
    assert not failures, "\n".join(failures)


def _member_data_offset(data: bytes, info: zipfile.ZipInfo) -> int:
    """Where ``info``'s stored bytes start in the archive ``data`` (after its local header)."""
    name_len, extra_len = struct.unpack("<HH", data[info.header_offset + 26 : info.header_offset + 30])
    return info.header_offset + 30 + name_len + extra_len


def _broken_deflate(npz: Path, member: str = "poses.npy") -> bytes:
    """``npz`` with 4 bytes of ``member``'s compressed data inverted where zlib itself fails (not only
    the CRC check after it): the first such place from the start of that data."""
    data = npz.read_bytes()
    with zipfile.ZipFile(npz) as z:
        info = z.getinfo(member)
    start = _member_data_offset(data, info)
    for offset in range(start, start + info.compress_size - 4):
        broken = data[:offset] + bytes(b ^ 0xFF for b in data[offset : offset + 4]) + data[offset + 4 :]
        try:
            zipfile.ZipFile(io.BytesIO(broken)).read(member)
        except zlib.error:
            return broken
        except zipfile.BadZipFile:
            continue
    raise AssertionError("no 4 inverted bytes break the deflate stream")


def test_npz_with_broken_compressed_data_is_one_line_error(originals, tmp_path, capsys):
    """A saved motion whose deflate stream is damaged (zlib.error inside numpy) is bad input for
    every command that reads it, reported in one line naming the file."""
    bad = tmp_path / "motion.npz"
    bad.write_bytes(_broken_deflate(originals["npz"]))
    for argv in (
        ["info", str(bad)],
        ["predict", "-i", str(bad), "-o", str(tmp_path / "p.npz")],
        ["render", str(bad), "-o", str(tmp_path / "r.png")],
    ):
        code, err = _run(argv, capsys)
        lines = [line for line in err.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1, err
        assert "motion.npz" in lines[0] and "corrupt compressed data" in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion.npz"]


def test_checkpoint_with_flipped_weights_is_refused(originals, tmp_path, capsys):
    """torch.load does not check a checkpoint's CRCs: 4 inverted bytes inside a weight tensor would
    load as wrong weights. The checkpoint reader checks them: one line, exit 2."""
    from shapecast.forecast.predictor import bundled_checkpoint

    data = bundled_checkpoint("dct_mlp").read_bytes()
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        info = max((i for i in z.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)  # the largest tensor
    at = _member_data_offset(data, info) + info.file_size // 2
    bad = tmp_path / "flipped.pt"
    bad.write_bytes(data[:at] + bytes(b ^ 0xFF for b in data[at : at + 4]) + data[at + 4 :])
    code, err = _run(["predict", "-c", str(bad), "-i", str(originals["npz"]), "-o", str(tmp_path / "p.npz")], capsys)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "flipped.pt" in lines[0] and "damaged checkpoint" in lines[0], err
    assert not (tmp_path / "p.npz").exists()
