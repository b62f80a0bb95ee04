"""The ``cmu`` kind of ``shapecast pack``: the CMU exponential-map text of Li et al. 2018,
``train|test/<action>/*.txt`` (120 Hz), its own train / test split."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from shapecast.data.formats.cmu import CMU_ACKNOWLEDGEMENT, list_cmu_files, read_cmu_txt
from shapecast.data.packing import PackItem, PackKind, folder_split, register_pack_kind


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


register_pack_kind(
    PackKind(
        "cmu",
        "cmu117",
        "CMU exponential-map text of Li et al. 2018: train|test/<action>/*.txt (120 Hz)",
        _cmu_list,
        _cmu_read,
        {"default": folder_split},
        acknowledgement=CMU_ACKNOWLEDGEMENT,
    )
)
