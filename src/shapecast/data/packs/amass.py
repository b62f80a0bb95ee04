"""The ``amass`` kind of ``shapecast pack``: an AMASS folder (or one .npz) of SMPL / SMPL-H / SMPL-X
fits, split by sub-dataset (Mao et al. 2020 and later); files in no AMASS sub-dataset's folder join
``test``."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from shapecast.data.formats.amass import read_amass_npz_with_model
from shapecast.data.packing import PackItem, PackKind, register_pack_kind, relative_name
from shapecast.errors import InputError

__all__ = ["AMASS_SPLITS", "AMASS_UNSPLIT", "amass_dataset_name"]


# Train / validation / test by AMASS sub-dataset (Mao et al. 2020 and later). Folder names of both
# AMASS releases are accepted.
AMASS_SPLITS = {
    "train": ("ACCAD", "MPI_Limits", "CMU", "Eyes_Japan_Dataset", "KIT", "EKUT", "TotalCapture", "TCD_handMocap"),
    "val": ("HumanEva", "MPI_HDM05", "SFU", "MPI_mosh"),
    "test": ("BMLrub",),
}
_AMASS_ALIASES = {
    "biomotionlab_ntroje": "BMLrub",
    "posepriorss": "MPI_Limits",
    "poseprior": "MPI_Limits",
    "eyes_japan": "Eyes_Japan_Dataset",
    "tcdhands": "TCD_handMocap",
    "hdm05": "MPI_HDM05",
    "mosh": "MPI_mosh",
}
# AMASS sub-datasets outside that protocol (both releases' spellings): packed, in no split.
AMASS_UNSPLIT = (
    "BMLhandball",
    "BMLmovi",
    "CNRS",
    "DanceDB",
    "DFaust",
    "DFaust_67",
    "GRAB",
    "HUMAN4D",
    "SOMA",
    "SSM",
    "SSM_synced",
    "Transitions",
    "Transitions_mocap",
    "WEIZMANN",
)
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
    name = relative_name(path, source)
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


register_pack_kind(
    PackKind(
        "amass",
        "smpl72",
        "AMASS folder (or one .npz): SMPL / SMPL-H / SMPL-X fits, splits by sub-dataset "
        "(files of no AMASS sub-dataset: test)",
        _amass_list,
        _amass_read,
        {"default": _amass_split},
        default_fps=25.0,
    )
)
