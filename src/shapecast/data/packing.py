"""``shapecast pack``: turn a dataset (folder or file) into a packed store, one sequence at a time.

Each dataset kind is a ``PackKind`` in a small registry: how to list its source files, how to
read one file into sequences, its representation, its split schemes and its default frame rate.
Built in: ``amass``, ``thesis``, ``h36m``, ``cmu``; ``h36m`` and ``cmu`` also pack as joint
positions (``representation="joints"``: ``h36m_joints66`` / ``cmu_joints75``, computed after any
resampling, so rotations are interpolated on SO(3) first). Other packages add kinds with
``register_pack_kind``: ``bvh`` (mocap retargeted to SMPL) is registered by
``shapecast.retarget.pack``, which the ``shapecast pack`` command imports.

Every kind also has the split scheme ``all``: every sequence in one split named ``all``. AMASS
files in no AMASS sub-dataset's folder (a user's own fits) join ``test``; a store with no train
sequence takes its normalisation statistics over all sequences (warned, unless the scheme is ``all``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from shapecast.data.formats.amass import read_amass_npz_with_model
from shapecast.data.formats.cmu import CMU_ACKNOWLEDGEMENT, list_cmu_files, read_cmu_txt
from shapecast.data.formats.h36m import H36M_ACTIONS, H36M_SPLITS, H36M_SUBJECTS, parse_h36m_name, read_h36m_txt
from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.data.formats.thesis import THESIS_ACTIONS, iter_thesis_h5
from shapecast.data.representation import JOINT_REPRESENTATIONS, REPRESENTATIONS
from shapecast.data.resample import resample
from shapecast.data.store import StoreWriter
from shapecast.errors import InputError
from shapecast.progress import progress_bar

__all__ = [
    "PackItem",
    "SkipFile",
    "PackKind",
    "PackReport",
    "register_pack_kind",
    "get_pack_kind",
    "pack_kinds",
    "pack",
    "pack_representation",
    "AMASS_SPLITS",
    "AMASS_UNSPLIT",
    "ALL_SPLIT",
]

ALL_SPLIT = "all"
"""The split scheme every kind has: each sequence in one split of this name (``shapecast evaluate
--split all`` scores every sequence of any store, this split or not)."""

@dataclass
class PackItem:
    """One sequence to store: its name (no '/'), motion, split-relevant info and extra attributes."""

    name: str
    motion: Motion | SkeletonMotion
    attrs: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PackKind:
    """A dataset kind for ``shapecast pack``.

    list_sources(source) -> files to read (in order; the progress bar counts them);
    read(path, source, warn, **options) -> PackItems of one file; split_schemes: {name: item ->
    split or None}, must contain ``default``; default_fps: None keeps the source rate;
    canonical_smpl: its SMPL poses are canonical (``shapecast.retarget.canonical``), so models
    trained on it canonicalise their inputs; options: the keyword options its ``read`` takes
    (``pack(..., options=)``, e.g. the ``bvh`` kind's joint map and gate).
    """

    name: str
    representation: str
    description: str
    list_sources: Callable[[Path, Callable[[str], None]], list[Path]]
    read: Callable[[Path, Path, Callable[[str], None]], Iterator[PackItem]]
    split_schemes: dict[str, Callable[[PackItem], str | None]]
    default_fps: float | None = None
    acknowledgement: str = ""
    actions: tuple[str, ...] | None = None
    canonical_smpl: bool = False
    options: tuple[str, ...] = ()


_KINDS: dict[str, PackKind] = {}


def register_pack_kind(kind: PackKind) -> PackKind:
    if "default" not in kind.split_schemes:
        raise ValueError(f"pack kind {kind.name}: split_schemes needs 'default'")
    _KINDS[kind.name] = kind
    return kind


def pack_kinds() -> dict[str, PackKind]:
    return dict(_KINDS)


def get_pack_kind(name: str) -> PackKind:
    kinds = pack_kinds()
    if name not in kinds:
        raise InputError(f"unknown dataset kind {name!r} (known: {', '.join(kinds)})")
    return kinds[name]


def _rel_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root) if root.is_dir() else Path(path.name)
    return ".".join(rel.with_suffix("").parts).replace("/", ".")


# --- AMASS -------------------------------------------------------------------------------------

# Train / validation / test by AMASS sub-dataset (Mao et al. 2020 and later). Folder names of both
# AMASS releases are accepted.
AMASS_SPLITS = {
    "train": ("ACCAD", "MPI_Limits", "CMU", "Eyes_Japan_Dataset", "KIT", "EKUT", "TotalCapture", "TCD_handMocap"),
    "val": ("HumanEva", "MPI_HDM05", "SFU", "MPI_mosh"),
    "test": ("BMLrub",),
}
_AMASS_ALIASES = {
    "biomotionlab_ntroje": "BMLrub", "posepriorss": "MPI_Limits", "poseprior": "MPI_Limits",
    "eyes_japan": "Eyes_Japan_Dataset", "tcdhands": "TCD_handMocap", "hdm05": "MPI_HDM05", "mosh": "MPI_mosh",
}  # fmt: skip
# AMASS sub-datasets outside that protocol (both releases' spellings): packed, in no split.
AMASS_UNSPLIT = (
    "BMLhandball", "BMLmovi", "CNRS", "DanceDB", "DFaust", "DFaust_67", "GRAB", "HUMAN4D", "SOMA", "SSM",
    "SSM_synced", "Transitions", "Transitions_mocap", "WEIZMANN",
)  # fmt: skip
_AMASS_CANON = {d.lower(): d for names in (*AMASS_SPLITS.values(), AMASS_UNSPLIT) for d in names}


def amass_dataset_name(folder: str) -> str:
    """Canonical AMASS sub-dataset name of a folder name (either release's spelling)."""
    low = folder.lower()
    return _AMASS_ALIASES.get(low, _AMASS_CANON.get(low, folder))


def _amass_list(source: Path, warn) -> list[Path]:
    if source.is_file():
        return [source]
    files = sorted(p for p in source.rglob("*.npz") if p.name != "shape.npz")
    if not files:
        raise InputError("no .npz motion files in this folder", source)
    return files


def _amass_read(path: Path, source: Path, warn) -> Iterator[PackItem]:
    try:
        motion, body_model = read_amass_npz_with_model(path)
    except InputError as e:
        if "shape file" in e.problem:
            return
        raise
    rel = path.relative_to(source).parts if source.is_dir() else (path.name,)
    first = rel[0] if len(rel) > 1 else (source.name if source.is_dir() else path.parent.name)
    dataset = amass_dataset_name(first)
    subject = rel[1] if len(rel) > 2 else motion.subject
    name = _rel_name(path, source)
    if len(rel) == 1 and source.is_dir():
        name = f"{source.name}.{name}"
    yield PackItem(name, motion, {"subject": subject, "dataset": dataset, "body_model": body_model})


def _amass_split(item: PackItem) -> str | None:
    """The split of the item's AMASS sub-dataset (None for those outside the protocol); files in
    no AMASS sub-dataset's folder (a user's own fits, the AMASS sample files) are ``test``: what
    one does with them is score them."""
    for split, names in AMASS_SPLITS.items():
        if item.attrs["dataset"] in names:
            return split
    return None if item.attrs["dataset"] in AMASS_UNSPLIT else "test"


# --- thesis HDF5 ----------------------------------------------------------------------------------


def _file_only(what: str):
    def list_sources(source: Path, warn) -> list[Path]:
        if not source.is_file():
            raise InputError(f"expected the {what} file", source)
        return [source]

    return list_sources


def _thesis_read(path: Path, source: Path, warn) -> Iterator[PackItem]:
    for name, motion, attrs in iter_thesis_h5(path):
        yield PackItem(name, motion, attrs)


def _subject_split(scheme: dict[str, tuple[str, ...]]):
    def split(item: PackItem) -> str | None:
        for name, subjects in scheme.items():
            if item.motion.subject in subjects:
                return name
        return None

    return split


# --- Human3.6M text -------------------------------------------------------------------------------


def _h36m_list(source: Path, warn) -> list[Path]:
    if source.is_file():
        return [source]
    if not any(source.glob("S*/*.txt")) and any(source.glob("*/S*/*.txt")):  # e.g. h3.6m/dataset/S1/...
        source = next(p.parent.parent for p in source.glob("*/S*/*.txt"))
    files = sorted(source.glob("S*/*.txt"), key=lambda p: (int(p.parent.name[1:]) if p.parent.name[1:].isdigit() else 99, p.name))
    if not files:
        raise InputError("no S*/<action>_<subaction>.txt files (Human3.6M exponential-map layout)", source)
    present = {(p.parent.name, p.stem.lower()) for p in files}
    subjects = sorted({p.parent.name for p in files} | set(H36M_SUBJECTS), key=lambda s: int(s[1:]) if s[1:].isdigit() else 99)
    missing = [f"{s}/{a}_{k}.txt" for s in subjects for a in H36M_ACTIONS for k in (1, 2) if (s, f"{a}_{k}") not in present]
    if missing:
        shown = ", ".join(missing[:40]) + (f", ... ({len(missing)} in all)" if len(missing) > 40 else "")
        warn(f"partial Human3.6M copy: {len(missing)} of {len(subjects) * 30} expected files missing: {shown}")
    return files


def _h36m_read(path: Path, source: Path, warn) -> Iterator[PackItem]:
    motion = read_h36m_txt(path)
    subject, action, sub = parse_h36m_name(path)
    if action not in H36M_ACTIONS:
        warn(f"{path}: action {action!r} is not one of the 15 Human3.6M actions; stored as is")
    yield PackItem(f"{subject or 'S?'}.{action}_{sub}", motion, {})


# --- CMU Li et al. 2018 text -----------------------------------------------------------------------


def _cmu_list(source: Path, warn) -> list[Path]:
    if source.is_file():
        return [source]
    files = sorted(list_cmu_files(source))  # path order, as packed stores always had
    for split in ("train", "test"):
        for folder in sorted(p for p in (source / split).glob("*") if p.is_dir()):
            if not any(folder.glob("*.txt")):
                warn(f"{folder}: no files (partial copy)")
    return files


def _cmu_read(path: Path, source: Path, warn) -> Iterator[PackItem]:
    motion = read_cmu_txt(path)
    split = motion.meta["split"] or "train"
    yield PackItem(f"{split}.{path.stem}", motion, {"folder": motion.meta["folder"], "split_folder": split})


for _kind in (
    PackKind(
        "amass", "smpl72", "AMASS folder (or one .npz): SMPL / SMPL-H / SMPL-X fits, splits by sub-dataset (files of no AMASS sub-dataset: test)",
        _amass_list, _amass_read, {"default": _amass_split}, default_fps=25.0,
    ),
    PackKind(
        "thesis", "smpl72", "the seed thesis's HDF5 of SMPL estimates from Human3.6M video (keys 000..205)",
        _file_only("thesis HDF5"), _thesis_read,
        {"default": _subject_split(H36M_SPLITS["default"]), "mao": _subject_split(H36M_SPLITS["mao"])},
        actions=THESIS_ACTIONS,
    ),
    PackKind(
        "h36m", "h36m99", "Human3.6M exponential-map text folder S*/<action>_<subaction>.txt (50 Hz)",
        _h36m_list, _h36m_read,
        {name: _subject_split(scheme) for name, scheme in H36M_SPLITS.items()},
        default_fps=25.0, actions=H36M_ACTIONS,
    ),
    PackKind(
        "cmu", "cmu117", "CMU exponential-map text of Li et al. 2018: train|test/<action>/*.txt (120 Hz)",
        _cmu_list, _cmu_read, {"default": lambda item: item.attrs["split_folder"]},
        acknowledgement=CMU_ACKNOWLEDGEMENT,
    ),
):  # fmt: skip
    register_pack_kind(_kind)


def pack_representation(kind: PackKind, representation: str | None) -> str:
    """The store representation of ``kind`` packed as ``representation``: None / ``default`` /
    the kind's own -> its own; ``joints`` (or the name itself) -> its joint-position layout."""
    if representation in (None, "", "default", kind.representation):
        return kind.representation
    joints = JOINT_REPRESENTATIONS.get(kind.representation)
    if joints is not None and representation == "joints":
        return joints
    # Any joint-position layout of the kind's own by name (h36m_joints48: the stochastic protocol's).
    named = sorted(n for n, r in REPRESENTATIONS.items() if r.source == kind.representation)
    if representation in named:
        return representation
    known = ", ".join(["default", *(["joints"] if joints else []), *named])
    raise InputError(f"kind {kind.name} has no representation {representation!r} (has: {known})")


class SkipFile(Exception):
    """Raised by a pack kind's reader for a file that must not enter the store (a conversion that
    failed its gate): ``pack`` skips the file with one warning line naming it and counts it."""


@dataclass
class PackReport:
    output: Path
    kind: str
    fps: float
    representation: str = ""
    sequences: int = 0
    frames: int = 0
    source_frames: int = 0
    split_sizes: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    seconds: float = 0.0


def pack(
    kind: str,
    source: str | Path,
    output: str | Path,
    *,
    fps: float | None = None,
    split: str = "default",
    stats: str = "train",
    compression: str | None = "none",
    representation: str | None = None,
    progress: bool = True,
    warn: Callable[[str], None] | None = None,
    options: dict | None = None,
) -> PackReport:
    """Pack ``source`` of dataset ``kind`` into the store ``output``; see ``shapecast pack --help``.
    ``representation``: None (the kind's own) or ``joints`` (h36m, cmu: joint positions in mm);
    ``options``: keyword options of the kind's reader (``PackKind.options``)."""
    k = get_pack_kind(kind)
    options = options or {}
    unknown = sorted(set(options) - set(k.options))
    if unknown:
        raise InputError(f"kind {kind} takes no {', '.join(unknown)} (it takes: {', '.join(k.options) or 'no options'})")
    rep_name = pack_representation(k, representation)
    source = Path(source)
    if not source.exists():
        raise InputError("source not found", source)
    if split not in k.split_schemes and split != ALL_SPLIT:
        raise InputError(f"kind {kind} has no split scheme {split!r} (has: {', '.join([*k.split_schemes, ALL_SPLIT])})")
    if stats not in ("train", "all"):
        raise InputError(f"--stats must be train or all, got {stats!r}")
    if fps is not None and not fps > 0:
        raise InputError(f"--fps must be > 0, got {fps}")
    if Path(output).resolve() == source.resolve():
        raise InputError("the output would overwrite the source; choose another --output", output)
    assign = k.split_schemes.get(split, lambda item: ALL_SPLIT)
    warnings: list[str] = []

    def _warn(msg: str) -> None:
        warnings.append(msg)
        if warn is not None:
            warn(msg)

    t0 = time.perf_counter()
    files = k.list_sources(source, _warn)
    target_fps = fps if fps is not None else k.default_fps
    report = PackReport(Path(output), kind, 0.0, rep_name, warnings=warnings)
    writer: StoreWriter | None = None
    unassigned = 0
    with progress_bar(f"pack {kind}", progress) as bar:
        task = bar.add_task("files", total=len(files))
        try:
            for path in files:
                try:
                    items = list(k.read(path, source, _warn, **options))
                except SkipFile as e:
                    report.skipped.append(str(path))
                    _warn(f"skipped {path}: {e}")
                    items = []
                for item in items:
                    report.source_frames += item.motion.num_frames
                    motion = resample(item.motion, target_fps)
                    if rep_name != k.representation:
                        motion = motion.as_joint_positions(rep_name)
                    if writer is None:
                        report.fps = motion.fps
                        writer = StoreWriter(
                            output, kind=kind, representation=rep_name, fps=motion.fps,
                            acknowledgement=k.acknowledgement, compression=compression, actions=k.actions,
                            attrs={"split_scheme": split, "source_root": str(source), "canonical_smpl": k.canonical_smpl},
                        )  # fmt: skip
                    elif abs(motion.fps - writer.fps) > 1e-6:
                        raise InputError(f"frame rate {motion.fps} differs from the store's {writer.fps}; pass --fps", path)
                    s = assign(item)
                    unassigned += s is None
                    extra = {k2: v for k2, v in item.attrs.items() if k2 != "split_folder"}
                    writer.add_motion(item.name, motion, split=s, source_fps=item.motion.fps, **extra)
                    report.sequences += 1
                    report.frames += motion.num_frames
                    if s is not None:
                        report.split_sizes[s] = report.split_sizes.get(s, 0) + 1
                bar.advance(task)
            if writer is None:
                raise InputError("no sequences found", source)
            if unassigned:
                _warn(f"{unassigned} sequence(s) belong to no split (stored, but not in /splits)")
            if stats == "train" and not report.split_sizes.get("train"):
                stats = "all"  # nothing to train on: the statistics can only be the whole store's
                if split != ALL_SPLIT:
                    _warn("no sequence is in the train split: normalisation statistics over all sequences")
            writer.finish(stats_over=stats)
        except BaseException as e:
            if writer is not None:
                writer.abort(e)
            raise
    report.seconds = time.perf_counter() - t0
    return report
