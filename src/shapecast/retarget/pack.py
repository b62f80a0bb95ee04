"""The ``bvh`` kind of ``shapecast pack``: a folder of mocap files (BVH, ASF/AMC) retargeted to SMPL.

``shapecast pack bvh FOLDER -o data.h5 [--fps 25]`` finds every ``.bvh`` and ``.amc`` below FOLDER
(an AMC takes the ASF of its subject beside it), converts each with the shipped joint map that
fits its rig (else the map inferred from its tree, names and motion, printed once per rig; the
files of the rig that ``--map`` names take that map), and
stores SMPL (``smpl72``). A conversion that fails the gate (``retarget.gate``; thresholds
``--gate FILE``) is skipped with one warning line and counted in the summary. Splits: a file below a
folder named ``train``, ``val`` or ``test`` joins that split, every other file ``train``. The retargeting
quality summary goes into each sequence's attributes.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

from shapecast.data.packing import PackItem, PackKind, SkipFile, folder_split, register_pack_kind
from shapecast.errors import InputError
from shapecast.retarget.core import retarget
from shapecast.retarget.gate import Gate, gate_failures, load_gate
from shapecast.retarget.joint_map import JointMap, map_summary
from shapecast.retarget.report import SUMMARY_KEYS, quality_report
from shapecast.retarget.sources import MOCAP_SUFFIXES, read_rig

__all__ = ["list_mocap_files", "read_mocap_items"]

_SPLITS = ("train", "val", "test")


def list_mocap_files(source: Path, warn: Callable[[str], None]) -> list[Path]:
    if source.is_file():
        return [source]
    files = sorted(p for p in source.rglob("*") if p.suffix.lower() in MOCAP_SUFFIXES and p.is_file())
    if not files:
        raise InputError(f"no {' or '.join(MOCAP_SUFFIXES)} files below this folder", source)
    return files


def _split(path: Path, root: Path) -> str:
    parts = path.relative_to(root).parts[:-1] if root.is_dir() else ()
    return next((p for p in parts if p in _SPLITS), "train")


def read_mocap_items(
    path: Path, source: Path, warn: Callable[[str], None], joint_map: JointMap | None = None, gate: Gate | None = None
) -> Iterator[PackItem]:
    """The SMPL conversion of one mocap file (``joint_map``: for the files of its rig, the others take
    the map that fits or the inferred one); SkipFile where it fails ``gate`` (None: the shipped thresholds)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rig = read_rig(path, joint_map)  # in the map's length unit
        if joint_map is not None and not joint_map.matches(rig.skeleton):
            rig, joint_map = (rig if joint_map.length_unit_m is None else read_rig(path)), None
    for w in caught:
        warn(str(w.message))
    rig, result = retarget(rig, joint_map)
    if result.retargeter.joint_map.extra.get("inferred"):
        warn(map_summary(result.retargeter.joint_map))  # the same line for every file of one rig: printed once
    report = quality_report(rig, result)
    failures = gate_failures(report, gate if gate is not None else load_gate())
    if failures:
        raise SkipFile(
            f"its conversion to SMPL ({report['joint_map']} joint map) failed the gate: {'; '.join(failures)}"
        )
    root = source if source.is_dir() else path.parent
    rel = path.relative_to(root)
    name = ".".join(rel.with_suffix("").parts)
    folder = path.parent.name if path.parent != root else ""
    motion = result.motion.replace(source=str(rel), action="" if folder in _SPLITS else folder)
    attrs = {
        "split_folder": _split(path, root),
        "joint_map": report["joint_map"],
        "retarget_reference": report["reference"],
        **{f"retarget_{k}": float(report[k]) for k in SUMMARY_KEYS},
    }
    yield PackItem(name, motion, attrs)


register_pack_kind(
    PackKind(
        "bvh",
        "smpl72",
        "folder of mocap files (.bvh, .amc + .asf) retargeted to SMPL-24 with the shipped joint maps",
        list_mocap_files,
        read_mocap_items,
        {"default": folder_split},
        canonical_smpl=True,
        options=("joint_map", "gate"),
    )
)
