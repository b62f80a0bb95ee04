"""The bundled sample dataset: all of the CMU exponential-map clips (Li et al. 2018 layout)
retargeted to SMPL-24 and packed as a store (``smpl72``, 25 fps, the clips' train/test split).

Choices, all recorded in the store's attributes:
- betas are zero (SMPL's mean shape): the root translation is scaled to its leg length instead;
- each file's first line, a rest-like placeholder frame of the source conversion (identical in
  every file), is dropped;
- 120 Hz -> 25 fps by slerp of the SMPL joint rotations and linear translation, after
  retargeting at the source rate (the quality figures stored per sequence are at 120 Hz);
- actions are the files' action names (``walking_extra/walking_10`` is ``walking``), the folder
  is kept in the ``folder`` attribute;
- the clips are kept as they are; ``source_root_jumps`` counts the frames where the source's root
  orientation jumps by more than 20 degrees in 1/120 s (glitches of the source conversion, in 8 of
  the 96 clips).

Deterministic: the same source gives the same arrays (tests rebuild and compare).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from shapecast.body.skeletons import cmu_skeleton
from shapecast.data.formats.cmu import CMU_ACKNOWLEDGEMENT, CMU_FPS, read_cmu_txt
from shapecast.data.formats.rig import RigMotion
from shapecast.data.resample import resample
from shapecast.data.store import StoreWriter
from shapecast.errors import InputError
from shapecast.retarget.core import Retargeter
from shapecast.retarget.joint_map import builtin_map
from shapecast.retarget.report import SUMMARY_KEYS, quality_report

__all__ = ["build_sample", "draw_sample_sheet", "list_cmu_files", "cmu_rig_motion", "SAMPLE_FPS", "SAMPLE_ACTIONS"]

SAMPLE_FPS = 25.0
SAMPLE_ACTIONS = ("basketball", "basketball_signal", "directing_traffic", "jumping", "running", "soccer", "walking", "washwindow")


def list_cmu_files(source: str | Path) -> list[Path]:
    """``source/{train,test}/<folder>/*.txt`` in a fixed order (split, folder, clip number)."""
    source = Path(source)
    files = [p for split in ("train", "test") for p in (source / split).glob("*/*.txt")]
    if not files:
        raise InputError("no train/<action>/*.txt or test/<action>/*.txt files (CMU Li et al. 2018 layout)", source)

    def key(p: Path):
        stem, _, num = p.stem.rpartition("_")
        return (("train", "test").index(p.parent.parent.name), p.parent.name, stem, int(num) if num.isdigit() else -1, p.name)

    return sorted(files, key=key)


def cmu_rig_motion(path: str | Path, drop_rest_frame: bool = True) -> tuple[RigMotion, dict]:
    """One CMU text file -> (RigMotion on the CMU-38 skeleton in metres, info: split/action/...)."""
    sm = read_cmu_txt(path)
    start = 1 if drop_rest_frame and sm.meta.get("rest_first_frame") else 0
    if sm.num_frames - start < 2:
        raise InputError("clip has fewer than 2 frames", path)
    rig = RigMotion(
        cmu_skeleton(), sm.local_rotmats()[start:], sm.root_position_m()[start:], sm.fps, "y", str(path), {"joint_map": "cmu38"}
    )
    info = {"split": sm.meta["split"], "folder": sm.meta["folder"], "action": sm.action, "subaction": sm.subaction, "dropped_frames": start}
    return rig, info


ROOT_JUMP_DEG = 20.0
"""A root turning more than this between two 120 Hz frames (2400 deg/s) is a glitch of the source."""


def root_jumps(rig: RigMotion, limit_deg: float = ROOT_JUMP_DEG) -> int:
    """Number of frame-to-frame root orientation changes above ``limit_deg`` (source glitches)."""
    r = rig.local_rotmats[:, 0]
    rel = r[:-1].transpose(-1, -2) @ r[1:]
    cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return int((torch.rad2deg(torch.arccos(cos)) > limit_deg).sum())


def build_sample(source: str | Path, output: str | Path, fps: float = SAMPLE_FPS, progress: bool = True) -> dict:
    """Retarget every clip under ``source`` and write the store ``output``; returns a summary
    (sequences, frames per split, mean quality figures)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    source = Path(source)
    files = list_cmu_files(source)
    retargeter = Retargeter(cmu_skeleton(), builtin_map("cmu38"))
    attrs = {
        "source_dataset": "CMU motion capture, exponential-map text of Li et al. 2018 (train/test folders)",
        "source_fps": CMU_FPS,
        "retarget_map": "cmu38",
        "retarget_betas": "zero (SMPL mean shape); root translation scaled by SMPL/source leg length",
        "retarget_leg_scale": retargeter.scale,
        "retarget_notes": "first line of each file (a rest placeholder) dropped; 120 Hz retargeted, then slerp to fps",
        "build_command": "shapecast build-sample --source ../shared/data/cmu-li2018 -o src/shapecast/sample_data/cmu_smpl.h5",
    }
    quality: dict[str, list[float]] = {k: [] for k in SUMMARY_KEYS}
    frames: dict[str, int] = {}
    columns = (TextColumn("retarget CMU -> SMPL"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with StoreWriter(
        output, kind="cmu", representation="smpl72", fps=fps, acknowledgement=CMU_ACKNOWLEDGEMENT, actions=SAMPLE_ACTIONS, attrs=attrs
    ) as writer, Progress(*columns, disable=not progress) as bar:
        task = bar.add_task("clips", total=len(files))
        for path in files:
            rig, info = cmu_rig_motion(path)
            result = retargeter(rig)
            report = quality_report(rig, result)
            rel = path.relative_to(source.parent) if source.parent != path else path
            motion = resample(result.motion.replace(action=info["action"], source=str(rel)), fps)
            name = f"{info['split']}.{path.stem}"
            writer.add_motion(
                name,
                motion,
                split=info["split"],
                subaction=info["subaction"],
                folder=info["folder"],
                source_fps=rig.fps,
                dropped_frames=info["dropped_frames"],
                source_root_jumps=root_jumps(rig),
                **{f"retarget_{k}": float(report[k]) for k in SUMMARY_KEYS},
            )
            for k in SUMMARY_KEYS:
                quality[k].append(float(report[k]))
            frames[info["split"]] = frames.get(info["split"], 0) + motion.num_frames
            bar.advance(task)
        writer.finish(stats_over="train")
    return {
        "output": str(output),
        "sequences": len(files),
        "frames": frames,
        "quality_mean": {k: float(np.nanmean(v)) for k, v in quality.items()},
        "quality_max": {k: float(np.nanmax(v)) for k, v in quality.items()},
    }


def draw_sample_sheet(source: str | Path, path: str | Path, frames_per_clip: int = 4) -> Path:
    """The contact sheet of the sample: the first clip of each action (train split first)."""
    from shapecast.retarget.contact_sheet import contact_sheet

    retargeter = Retargeter(cmu_skeleton(), builtin_map("cmu38"))
    clips, seen = [], set()
    for p in list_cmu_files(source):
        rig, info = cmu_rig_motion(p)
        if info["action"] not in seen:
            seen.add(info["action"])
            clips.append((f"{info['split']}/{p.stem}", rig, retargeter(rig)))
    return contact_sheet(clips, path, frames_per_clip)
