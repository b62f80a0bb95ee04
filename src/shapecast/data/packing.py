"""``shapecast pack``: turn a dataset (folder or file) into a packed store, one sequence at a time.

Each dataset kind is a ``PackKind`` in a small registry: how to list its source files, how to
read one file into sequences, its representation, its split schemes and its default frame rate.
One module per kind in ``shapecast.data.packs`` (``amass``, ``thesis``, ``h36m``, ``cmu``) registers
it, found by name as models are; ``h36m`` and ``cmu`` also pack as joint positions
(``representation="joints"``: ``h36m_joints66`` / ``cmu_joints75``, computed after any resampling,
so rotations are interpolated on SO(3) first). A kind that reads through a later layer registers
from there: ``bvh`` (mocap retargeted to SMPL) from ``shapecast.retarget.pack``, which the
``shapecast pack`` command imports.

Every kind also has the split scheme ``all``: every sequence in one split named ``all``. AMASS
files in no AMASS sub-dataset's folder (a user's own fits) join ``test``; a store with no train
sequence takes its normalisation statistics over all sequences (warned, unless the scheme is ``all``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from shapecast.data.motion import Motion, SkeletonMotion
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
    "file_only",
    "subject_split",
    "folder_split",
    "relative_name",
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
    """Add ``kind`` to the registry: ``shapecast pack NAME`` and ``pack(NAME, ...)`` find it by name."""
    if kind.name in _KINDS and _KINDS[kind.name] is not kind:
        raise ValueError(f"pack kind name {kind.name!r} already registered")
    if "default" not in kind.split_schemes:
        raise ValueError(f"pack kind {kind.name}: split_schemes needs 'default'")
    _KINDS[kind.name] = kind
    return kind


def pack_kinds() -> dict[str, PackKind]:
    import shapecast.data.packs  # noqa: F401  (registers the built-in kinds)

    return dict(_KINDS)


def get_pack_kind(name: str) -> PackKind:
    kinds = pack_kinds()
    if name not in kinds:
        raise InputError(f"unknown dataset kind {name!r} (known: {', '.join(kinds)})")
    return kinds[name]


def relative_name(path: Path, root: Path) -> str:
    """A sequence name from a file's path below ``root``: its folders and stem joined by dots."""
    rel = path.relative_to(root) if root.is_dir() else Path(path.name)
    return ".".join(rel.with_suffix("").parts).replace("/", ".")


def file_only(what: str) -> Callable[[Path, Callable[[str], None]], list[Path]]:
    """``list_sources`` of a kind whose source is one file (``what`` names it in the error)."""

    def list_sources(source: Path, warn) -> list[Path]:
        if not source.is_file():
            raise InputError(f"expected the {what} file", source)
        return [source]

    return list_sources


def subject_split(scheme: dict[str, tuple[str, ...]]) -> Callable[[PackItem], str | None]:
    """A split scheme by subject: ``{split: (subject, ...)}``; a subject in none: no split."""

    def split(item: PackItem) -> str | None:
        for name, subjects in scheme.items():
            if item.motion.subject in subjects:
                return name
        return None

    return split


def folder_split(item: PackItem) -> str:
    """The split scheme of a kind whose files lie in split folders (``train/``, ``test/``): the
    item's ``split_folder`` attribute (which ``pack`` does not store)."""
    return item.attrs["split_folder"]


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
        raise InputError(
            f"kind {kind} takes no {', '.join(unknown)} (it takes: {', '.join(k.options) or 'no options'})"
        )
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
                            output,
                            kind=kind,
                            representation=rep_name,
                            fps=motion.fps,
                            acknowledgement=k.acknowledgement,
                            compression=compression,
                            actions=k.actions,
                            attrs={
                                "split_scheme": split,
                                "source_root": str(source),
                                "canonical_smpl": k.canonical_smpl,
                            },
                        )
                    elif abs(motion.fps - writer.fps) > 1e-6:
                        raise InputError(
                            f"frame rate {motion.fps} differs from the store's {writer.fps}; pass --fps", path
                        )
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
