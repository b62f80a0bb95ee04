"""CMU motion capture in the exponential-map text format of Li et al. 2018 (117 values per line,
120 Hz, ``train|test/<action folder>/<action>_<n>.txt``), kept in its 38-joint skeleton
(representation ``cmu117``).

Checked on the released files: the root position is in ASF length units (pelvis about 1.0 m high)
and at 120 Hz walking moves the root at about 1.3 m/s, so the raw rate is 120 Hz. Each file's
first line is a rest-like frame (root rotation exactly zero, a jump of ~20x the usual frame-to-frame
change); it is kept, as the benchmark code keeps it, and flagged in ``meta["rest_first_frame"]``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from shapecast.data.formats._text import read_float_table
from shapecast.data.motion import RigMotion, SkeletonMotion
from shapecast.errors import InputError

CMU_FPS = 120.0
CMU_ACKNOWLEDGEMENT = (
    "The data used in this project was obtained from mocap.cs.cmu.edu. "
    "The database was created with funding from NSF EIA-0196217."
)

_NAME = re.compile(r"^(?P<action>.+?)_(?P<sub>\d+)$")


def parse_cmu_name(path: str | Path) -> tuple[str, str, str]:
    """``.../train/walking_extra/walking_10.txt`` -> (split "train", action "walking", "10").

    The action is the file name's stem without its number (the folder ``walking_extra`` holds
    more walking clips)."""
    path = Path(path)
    m = _NAME.match(path.stem)
    sub = m["sub"] if m else ""
    action = m["action"] if m else path.stem
    split = path.parent.parent.name if path.parent.parent.name in ("train", "test", "val") else ""
    return split, action, sub


def list_cmu_files(source: str | Path) -> list[Path]:
    """``source/{train,test}/<folder>/*.txt`` in a fixed order (split, folder, clip number)."""
    source = Path(source)
    files = [p for split in ("train", "test") for p in (source / split).glob("*/*.txt")]
    if not files:
        raise InputError("no train/<action>/*.txt or test/<action>/*.txt files (CMU Li et al. 2018 layout)", source)

    def key(p: Path):
        stem, _, num = p.stem.rpartition("_")
        return (
            ("train", "test").index(p.parent.parent.name),
            p.parent.name,
            stem,
            int(num) if num.isdigit() else -1,
            p.name,
        )

    return sorted(files, key=key)


def _rest_first_frame(data: np.ndarray) -> bool:
    if data.shape[0] < 3 or np.any(data[0, 3:6] != 0):
        return False
    jump = np.abs(data[1] - data[0]).mean()
    usual = np.abs(np.diff(data[1:], axis=0)).mean()
    return bool(jump > 5 * max(usual, 1e-9))


def read_cmu_txt(path: str | Path, fps: float = CMU_FPS) -> SkeletonMotion:
    """One CMU exponential-map file -> SkeletonMotion (cmu117, root position in ASF units)."""
    split, action, sub = parse_cmu_name(path)
    data = read_float_table(path, 117)
    meta = {"split": split, "folder": Path(path).parent.name, "rest_first_frame": _rest_first_frame(data)}
    return SkeletonMotion(data, "cmu117", fps, action=action, subaction=sub, source=str(path), meta=meta)


def read_cmu_rig(path: str | Path, drop_rest_frame: bool = True, unit_m: float | None = None) -> RigMotion:
    """One CMU exponential-map file as a rig: the CMU-38 skeleton in metres (``unit_m``: metres per
    file unit, default the ASF unit) with its local rotations; the first line dropped where it is
    the rest placeholder. ``meta``: split, folder, action, subaction, dropped_frames, joint_map."""
    from shapecast.body.skeletons import CMU_UNIT_M, cmu_skeleton

    sm = read_cmu_txt(path)
    start = 1 if drop_rest_frame and sm.meta.get("rest_first_frame") else 0
    if sm.num_frames - start < 2:
        raise InputError("clip has fewer than 2 frames", path)
    skeleton = cmu_skeleton()
    factor = 1.0 if unit_m is None else unit_m / CMU_UNIT_M
    meta = {
        "split": sm.meta["split"],
        "folder": sm.meta["folder"],
        "action": sm.action,
        "subaction": sm.subaction,
        "dropped_frames": start,
        "joint_map": "cmu38",
        "file_unit_m": CMU_UNIT_M,
    }
    rig = RigMotion(skeleton, sm.local_rotmats()[start:], sm.root_position_m()[start:], sm.fps, "y", str(path), meta)
    return rig if factor == 1.0 else rig.rescaled(factor)
