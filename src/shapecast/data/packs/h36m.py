"""The ``h36m`` kind of ``shapecast pack``: the Human3.6M exponential-map text folder
``S*/<action>_<subaction>.txt`` (50 Hz), split by subject; a partial copy warns with the files it lacks."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from shapecast.data.formats.h36m import H36M_ACTIONS, H36M_SPLITS, H36M_SUBJECTS, parse_h36m_name, read_h36m_txt
from shapecast.data.packing import PackItem, PackKind, register_pack_kind, subject_split
from shapecast.errors import InputError


def _h36m_list(source: Path, warn) -> list[Path]:
    if source.is_file():
        return [source]
    if not any(source.glob("S*/*.txt")) and any(source.glob("*/S*/*.txt")):  # e.g. h3.6m/dataset/S1/...
        source = next(p.parent.parent for p in source.glob("*/S*/*.txt"))
    files = sorted(
        source.glob("S*/*.txt"), key=lambda p: (int(p.parent.name[1:]) if p.parent.name[1:].isdigit() else 99, p.name)
    )
    if not files:
        raise InputError("no S*/<action>_<subaction>.txt files (Human3.6M exponential-map layout)", source)
    present = {(p.parent.name, p.stem.lower()) for p in files}
    subjects = sorted(
        {p.parent.name for p in files} | set(H36M_SUBJECTS), key=lambda s: int(s[1:]) if s[1:].isdigit() else 99
    )
    missing = [
        f"{s}/{a}_{k}.txt" for s in subjects for a in H36M_ACTIONS for k in (1, 2) if (s, f"{a}_{k}") not in present
    ]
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


register_pack_kind(
    PackKind(
        "h36m",
        "h36m99",
        "Human3.6M exponential-map text folder S*/<action>_<subaction>.txt (50 Hz)",
        _h36m_list,
        _h36m_read,
        {name: subject_split(scheme) for name, scheme in H36M_SPLITS.items()},
        default_fps=25.0,
        actions=H36M_ACTIONS,
    )
)
