"""Motion file readers with format detection by content (not only by file name).

Formats: AMASS / shapecast ``.npz`` (SMPL, SMPL-H, SMPL-X), the thesis HDF5 layout, packed stores,
Human3.6M (99 values per line) and CMU Li et al. 2018 (117) exponential-map text, the results of
the video estimators VIBE / PARE, 4D-Humans and WHAM (``formats.video_estimates``), and mocap rigs
(BVH, ASF/AMC: ``RigMotion`` of ``formats.rig``, read by ``formats.bvh`` / ``formats.asfamc``).
One registry (``register_reader``) serves them all; a reader that can give a mocap rig (BVH, ASF/AMC,
CMU text) also has ``rig``, which takes the length unit (a joint map's ``length_unit_m``).

- ``detect_format(path) -> str``
- ``read_any(path, sequence=None) -> Motion | SkeletonMotion | RigMotion``: one motion; for files
  holding many sequences (thesis HDF5, packed store) name the ``sequence`` (or the file must hold
  exactly one).
- ``read_motion(path)``: the same, but only SMPL motion (used by ``Motion.load``).
- ``read_rig(path, unit_m=None, asf=None) -> RigMotion``: a mocap file as a rig, for retargeting.
- ``iter_sequences(path) -> (name, motion, attrs)`` over every sequence of any file.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from shapecast.data.formats._text import first_line_width
from shapecast.data.formats.amass import read_amass_npz
from shapecast.data.formats.cmu import read_cmu_rig, read_cmu_txt
from shapecast.data.formats.h36m import read_h36m_txt
from shapecast.data.formats.thesis import iter_thesis_h5
from shapecast.data.formats.video_estimates import is_video_estimate, read_video_estimate
from shapecast.data.motion import Motion, MotionBase, RigMotion, SkeletonMotion
from shapecast.errors import InputError

__all__ = [
    "SkeletonMotion",
    "Reader",
    "register_reader",
    "detect_format",
    "read_any",
    "read_motion",
    "read_rig",
    "iter_sequences",
    "read_amass_npz",
    "read_h36m_txt",
    "read_cmu_txt",
    "iter_thesis_h5",
]

AnyMotion = MotionBase  # Motion, SkeletonMotion or RigMotion
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_ZIP_MAGIC = b"PK\x03\x04"


@dataclass(frozen=True)
class Reader:
    """A file format: ``sniff(path, head)`` says whether ``path`` (first 512 bytes ``head``) is one;
    ``read(path)`` returns one motion; ``iterate(path)`` (optional) yields (name, motion, attrs);
    ``rig(path, unit_m, asf)`` (mocap formats) the file as a rig, lengths in ``unit_m`` metres per
    file unit (None: the file's or a guess), an ASF/AMC take with the skeleton ``asf`` (None: beside it)."""

    name: str
    sniff: Callable[[Path, bytes], bool]
    read: Callable[[Path], AnyMotion] | None = None
    iterate: Callable[[Path], Iterator[tuple[str, AnyMotion, dict]]] | None = None
    rig: Callable[[Path, float | None, Path | None], RigMotion] | None = None


def _hdf5_kind(path: Path) -> str | None:
    import h5py

    from shapecast.data.formats.thesis import is_thesis_h5

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") in ("shapecast-store", b"shapecast-store"):
                return "store"
            return "thesis" if is_thesis_h5(f) else None
    except OSError:
        return None


def _is_video_estimate(path: Path, head: bytes) -> bool:
    suffix_or_zip = path.suffix.lower() in (".pkl", ".pickle", ".joblib", ".pt") or head.startswith(_ZIP_MAGIC)
    return suffix_or_zip and is_video_estimate(path)


def _bvh_rig(path: Path, unit_m: float | None = None, asf: Path | None = None) -> RigMotion:
    from shapecast.data.formats.bvh import read_bvh

    return read_bvh(path, unit_m=unit_m)


def _amc_rig(path: Path, unit_m: float | None = None, asf: Path | None = None) -> RigMotion:
    from shapecast.data.formats.asfamc import find_asf, read_asf_amc

    return read_asf_amc(asf if asf is not None else find_asf(path), path, unit_m=unit_m)


def _cmu_rig(path: Path, unit_m: float | None = None, asf: Path | None = None) -> RigMotion:
    return read_cmu_rig(path, unit_m=unit_m)


def _is_amc(path: Path, head: bytes) -> bool:
    text = head.lstrip().upper()
    return path.suffix.lower() == ".amc" or (
        text.startswith((b"#", b":FULLY-SPECIFIED", b":DEGREES")) and b":DEGREES" in head.upper()
    )


def _iter_store(path: Path):
    from shapecast.data.store import Store

    with Store(path) as store:
        for name in store.sequence_names():
            yield name, store.motion(name), store.attrs(name)


def _single(reader: Callable[[Path], AnyMotion]):
    def iterate(path: Path):
        motion = reader(path)
        yield Path(path).stem, motion, {}

    return iterate


_READERS: list[Reader] = []


def register_reader(reader: Reader) -> Reader:
    """Add a format: ``read_any``, ``detect_format`` and ``iter_sequences`` (``read_rig`` where it
    has ``rig``) try it after the ones registered before it; the first whose ``sniff`` accepts a
    file reads it."""
    if any(r.name == reader.name for r in _READERS):
        raise ValueError(f"reader name {reader.name!r} already registered")
    _READERS.append(reader)
    return reader


for _reader in (
    Reader("store", lambda p, h: h.startswith(_HDF5_MAGIC) and _hdf5_kind(p) == "store", iterate=_iter_store),
    Reader(
        "thesis",
        lambda p, h: h.startswith(_HDF5_MAGIC) and _hdf5_kind(p) == "thesis",
        iterate=lambda p: iter_thesis_h5(p),
    ),
    Reader("video-estimate", _is_video_estimate, read=read_video_estimate),
    Reader("amass", lambda p, h: h.startswith(_ZIP_MAGIC), read=read_amass_npz),
    Reader("bvh", lambda p, h: h.lstrip().upper().startswith(b"HIERARCHY"), read=_bvh_rig, rig=_bvh_rig),
    Reader("asf-amc", _is_amc, read=_amc_rig, rig=_amc_rig),
    Reader("h36m", lambda p, h: first_line_width(p) == 99, read=read_h36m_txt),
    Reader("cmu", lambda p, h: first_line_width(p) == 117, read=read_cmu_txt, rig=_cmu_rig),
):
    register_reader(_reader)


def _find_reader(path: str | Path) -> tuple[Path, Reader]:
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a motion file", path)
    if not path.exists():
        raise InputError("file not found", path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror})", path) from None
    if not head:
        raise InputError("file is empty", path)
    for reader in _READERS:
        if reader.sniff(path, head):
            return path, reader
    if head.startswith(_HDF5_MAGIC):
        raise InputError(_hdf5_problem(path), path)
    width = first_line_width(path)
    hint = f" (text with {width} values per line; H3.6M has 99, CMU 117)" if width else ""
    raise InputError(f"unknown motion format{hint}", path)


def _hdf5_problem(path: Path) -> str:
    """Why an HDF5 file is neither a store nor the thesis layout."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            keys = sorted(f.keys())
    except OSError as e:
        return f"unreadable HDF5 file, truncated or corrupt ({str(e).splitlines()[0][:120]})"
    shown = ", ".join(keys[:6]) + (", ..." if len(keys) > 6 else "") or "none"
    return f"HDF5 file that is neither a shapecast store nor the thesis layout (top-level keys: {shown})"


def detect_format(path: str | Path) -> str:
    """Name of the format of ``path``: store, thesis, video-estimate, amass, bvh, asf-amc, h36m or cmu."""
    return _find_reader(path)[1].name


def iter_sequences(path: str | Path) -> Iterator[tuple[str, AnyMotion, dict]]:
    """Every sequence in ``path`` as (name, Motion | SkeletonMotion, extra attributes)."""
    path, reader = _find_reader(path)
    if reader.iterate is not None:
        yield from reader.iterate(path)
    else:
        yield from _single(reader.read)(path)


def read_any(path: str | Path, sequence: str | None = None) -> AnyMotion:
    """One motion from any known file; multi-sequence files need ``sequence`` unless they hold one."""
    path, reader = _find_reader(path)
    if reader.read is not None and sequence is None:
        return reader.read(path)
    found = []
    for name, motion, _ in iter_sequences(path):
        if sequence is None:
            found.append(name)
            if len(found) > 1:
                break
            first = motion
        elif name == sequence:
            return motion
    if sequence is not None:
        raise InputError(f"no sequence {sequence!r} in this {reader.name} file", path)
    if len(found) == 1:
        return first
    raise InputError(f"{reader.name} file holds several sequences; name one (e.g. {found[0]!r})", path)


def rig_format(path: str | Path) -> str | None:
    """The name of ``path``'s format if it is a mocap rig's (bvh, asf-amc, cmu), else None."""
    _, reader = _find_reader(path)
    return reader.name if reader.rig is not None else None


def read_rig(path: str | Path, unit_m: float | None = None, asf: str | Path | None = None) -> RigMotion:
    """A mocap file (BVH, ASF/AMC, CMU text: found by content) as a ``RigMotion`` in metres;
    ``unit_m``: metres per file length unit (a joint map's ``length_unit_m``; None: the file's own
    or, for BVH, a guess); ``asf``: the skeleton of an AMC take (None: the subject's beside it)."""
    path, reader = _find_reader(path)
    if reader.rig is None:
        rigs = ", ".join(r.name for r in _READERS if r.rig is not None)
        raise InputError(f"a {reader.name} file is not motion capture of a rig (retargeting reads {rigs})", path)
    return reader.rig(path, unit_m, None if asf is None else Path(asf))


def read_motion(path: str | Path, sequence: str | None = None) -> Motion:
    """SMPL motion from any known file (AMASS / shapecast npz, thesis HDF5, store, video estimates)."""
    motion = read_any(path, sequence)
    if motion.representation is None:
        raise InputError(f"{type(motion).__name__} of a mocap rig, not SMPL motion (retarget it first)", path)
    if motion.representation != Motion.representation:
        raise InputError(
            f"{motion.representation} motion of the {motion.rep.skeleton_name} skeleton, not SMPL (retarget it first)",
            path,
        )
    return motion
