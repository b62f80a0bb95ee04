"""Human3.6M exponential-map text files (``S<subject>/<action>_<subaction>.txt``, 99 values per
line, 50 Hz), kept in their own 32-joint skeleton (representation ``h36m99``)."""

from __future__ import annotations

import re
from pathlib import Path

from shapecast.data.formats._text import read_float_table
from shapecast.data.motion import SkeletonMotion

H36M_FPS = 50.0
# The 15 actions in the order of the benchmark code (Martinez et al. 2017), i.e. one-hot order.
H36M_ACTIONS = (
    "walking",
    "eating",
    "smoking",
    "discussion",
    "directions",
    "greeting",
    "phoning",
    "posing",
    "purchases",
    "sitting",
    "sittingdown",
    "takingphoto",
    "waiting",
    "walkingdog",
    "walkingtogether",
)
H36M_SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11")
H36M_SPLITS = {
    "default": {"train": ("S1", "S6", "S7", "S8", "S9", "S11"), "test": ("S5",)},
    "mao": {"train": ("S1", "S6", "S7", "S8", "S9"), "val": ("S11",), "test": ("S5",)},
    # The stochastic protocol's (DLow, GSPS, BeLFusion, HumanMAC; shapecast.evaluation.diversity).
    "dlow": {"train": ("S1", "S5", "S6", "S7", "S8"), "test": ("S9", "S11")},
}

_NAME = re.compile(r"^(?P<action>[a-z]+)_(?P<sub>\d+)$", re.IGNORECASE)


def parse_h36m_name(path: str | Path) -> tuple[str, str, str]:
    """``.../S1/walking_1.txt`` -> ("S1", "walking", "1"); parts it cannot read are ""."""
    path = Path(path)
    m = _NAME.match(path.stem)
    action, sub = (m["action"].lower(), m["sub"]) if m else (path.stem.lower(), "")
    subject = path.parent.name if re.fullmatch(r"S\d+", path.parent.name) else ""
    return subject, action, sub


def read_h36m_txt(path: str | Path, fps: float = H36M_FPS) -> SkeletonMotion:
    """One H3.6M exponential-map file -> SkeletonMotion (h36m99, translation in the file's mm)."""
    subject, action, sub = parse_h36m_name(path)
    data = read_float_table(path, 99)
    return SkeletonMotion(data, "h36m99", fps, subject=subject, action=action, subaction=sub, source=str(path))
