"""The ``thesis`` kind of ``shapecast pack``: the seed thesis's HDF5 of SMPL estimates from Human3.6M
video (keys 000..205), split by subject."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from shapecast.data.formats.h36m import H36M_SPLITS
from shapecast.data.formats.thesis import THESIS_ACTIONS, iter_thesis_h5
from shapecast.data.packing import PackItem, PackKind, file_only, register_pack_kind, subject_split


def _thesis_read(path: Path, source: Path, warn) -> Iterator[PackItem]:
    for name, motion, attrs in iter_thesis_h5(path):
        yield PackItem(name, motion, attrs)


register_pack_kind(
    PackKind(
        "thesis",
        "smpl72",
        "the seed thesis's HDF5 of SMPL estimates from Human3.6M video (keys 000..205)",
        file_only("thesis HDF5"),
        _thesis_read,
        {"default": subject_split(H36M_SPLITS["default"]), "mao": subject_split(H36M_SPLITS["mao"])},
        actions=THESIS_ACTIONS,
    )
)
