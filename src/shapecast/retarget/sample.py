"""The bundled sample dataset: every free motion capture source beside the CMU exponential-map clips
(Li et al. 2018 layout) retargeted to canonical SMPL-24 and packed as one store (``smpl72``, 25 fps).

Sources (``source_group`` attribute of each sequence), all CMU captures:
- ``li2018``: the 96 exponential-map clips, their own train/test split (test is the evaluation set);
- ``asfamc``: the raw ASF/AMC takes 01_01 (playground jumps) and 11_01 (soccer kick), train;
- ``bvh131``: subject 131's start-walk-stop takes on the 30-joint BVH rig, train;
- ``salsa``: subject 60's 14 salsa dances on the 42-joint rig, train.
``cmu-bvh/01_01.bvh`` is the same take as ``cmu-asfamc/01_01.amc`` (it converts to the same SMPL
poses, a test checks it) and is left out so the take counts once.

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
from shapecast.data.formats.cmu import CMU_ACKNOWLEDGEMENT, CMU_FPS, list_cmu_files, read_cmu_rig
from shapecast.data.motion import RigMotion
from shapecast.data.resample import resample
from shapecast.data.store import StoreWriter
from shapecast.progress import progress_bar
from shapecast.retarget.core import Retargeter
from shapecast.retarget.joint_map import builtin_map
from shapecast.retarget.report import SUMMARY_KEYS, quality_report

__all__ = [
    "build_sample",
    "draw_sample_sheet",
    "list_cmu_files",
    "list_extra_files",
    "SAMPLE_FPS",
    "SAMPLE_ACTIONS",
    "SAMPLE_EXTRAS",
    "SOURCE_GROUPS",
]

SAMPLE_FPS = 25.0
SAMPLE_ACTIONS = (
    "basketball",
    "basketball_signal",
    "directing_traffic",
    "jumping",
    "running",
    "salsa",
    "soccer",
    "walking",
    "washwindow",
)
# Beside the li2018 folder: (glob under the shared data root, action, source group), all train.
SAMPLE_EXTRAS = (
    ("cmu-asfamc/01_01.amc", "jumping", "asfamc"),
    ("cmu-asfamc/11_01.amc", "soccer", "asfamc"),
    ("cmu-bvh/131_*.bvh", "walking", "bvh131"),
    ("cmu-bvh/salsa/*.bvh", "salsa", "salsa"),
)
SOURCE_GROUPS = ("li2018", "asfamc", "bvh131", "salsa")


def list_extra_files(data_root: str | Path) -> list[tuple[Path, str, str]]:
    """(file, action, source group) of the ``SAMPLE_EXTRAS`` present under ``data_root``, in a fixed order."""
    root = Path(data_root)
    return [(p, action, group) for pattern, action, group in SAMPLE_EXTRAS for p in sorted(root.glob(pattern))]


ROOT_JUMP_DEG = 20.0
"""A root turning more than this between two 120 Hz frames (2400 deg/s) is a glitch of the source."""


def root_jumps(rig: RigMotion, limit_deg: float = ROOT_JUMP_DEG) -> int:
    """Number of frame-to-frame root orientation changes above ``limit_deg`` (source glitches)."""
    r = rig.local_rotmats[:, 0]
    rel = r[:-1].transpose(-1, -2) @ r[1:]
    cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return int((torch.rad2deg(torch.arccos(cos)) > limit_deg).sum())


def build_sample(
    source: str | Path, output: str | Path, fps: float = SAMPLE_FPS, progress: bool = True, extras: bool = True
) -> dict:
    """Retarget every li2018 clip under ``source`` and, with ``extras``, the ``SAMPLE_EXTRAS`` found
    beside it (``source``'s parent folder), and write the store ``output``; returns a summary
    (sequences, frames per split and per source group, mean quality figures)."""
    from shapecast.retarget.core import retarget
    from shapecast.retarget.sources import read_rig

    source = Path(source)
    files = list_cmu_files(source)
    extra_files = list_extra_files(source.parent) if extras else []
    retargeter = Retargeter(cmu_skeleton(), builtin_map("cmu38"))
    attrs = {
        "source_dataset": "CMU motion capture: the exponential-map text of Li et al. 2018 (train/test folders), "
        "and beside it the ASF/AMC takes 01_01, 11_01 and the BVH takes 131_*, salsa 60_* (train)",
        "source_groups": ", ".join(SOURCE_GROUPS),
        "canonical_smpl": True,
        "source_fps": CMU_FPS,
        "retarget": (
            "canonical (shapecast.retarget.canonical): trunk from the rig's segments turned onto SMPL's at each "
            "clip's standing frames (shapecast.retarget.reference), spread along the spine; limbs from joint "
            "positions, twist from the hinge axes"
        ),
        "retarget_map": "cmu38 (li2018); the shipped map that fits (others)",
        "retarget_betas": "zero (SMPL mean shape); root translation scaled by SMPL/source leg length",
        "retarget_leg_scale": retargeter.scale,
        "retarget_notes": (
            "first line of each li2018 file (a rest placeholder) dropped; 120 Hz retargeted, then slerp to fps"
        ),
        "build_command": f"shapecast build-sample --source {source} -o {output}",
    }
    quality: dict[str, list[float]] = {k: [] for k in SUMMARY_KEYS}
    frames: dict[str, int] = {}
    groups: dict[str, int] = {}
    with (
        StoreWriter(
            output,
            kind="cmu",
            representation="smpl72",
            fps=fps,
            acknowledgement=CMU_ACKNOWLEDGEMENT,
            actions=SAMPLE_ACTIONS,
            attrs=attrs,
        ) as writer,
        progress_bar("retarget CMU -> SMPL", progress) as bar,
    ):
        task = bar.add_task("clips", total=len(files) + len(extra_files))

        def add(name: str, rig: RigMotion, result, split: str, group: str, rel: Path, action: str, **more) -> None:
            report = quality_report(rig, result)
            motion = resample(result.motion.replace(action=action, source=str(rel)), fps)
            writer.add_motion(
                name,
                motion,
                split=split,
                source_group=group,
                source_fps=rig.fps,
                source_root_jumps=root_jumps(rig),
                joint_map=result.retargeter.joint_map.name,
                retarget_reference=report["reference"],
                **more,
                **{f"retarget_{k}": float(report[k]) for k in SUMMARY_KEYS},
            )
            for k in SUMMARY_KEYS:
                quality[k].append(float(report[k]))
            frames[split] = frames.get(split, 0) + motion.num_frames
            groups[group] = groups.get(group, 0) + motion.num_frames
            bar.advance(task)

        for path in files:
            rig = read_cmu_rig(path)
            info = rig.meta
            add(
                f"{info['split']}.{path.stem}",
                rig,
                retargeter(rig),
                info["split"],
                "li2018",
                path.relative_to(source.parent),
                info["action"],
                subaction=info["subaction"],
                folder=info["folder"],
                dropped_frames=info["dropped_frames"],
            )
        for path, action, group in extra_files:
            rig, result = retarget(read_rig(path))
            add(
                f"train.{group}.{path.stem}",
                rig,
                result,
                "train",
                group,
                path.relative_to(source.parent),
                action,
                subject=path.stem.split("_")[0],
            )
        writer.finish(stats_over="train")
    return {
        "output": str(output),
        "sequences": len(files) + len(extra_files),
        "frames": frames,
        "groups": groups,
        "quality_mean": {k: float(np.nanmean(v)) for k, v in quality.items()},
        "quality_max": {k: float(np.nanmax(v)) for k, v in quality.items()},
    }


def draw_sample_sheet(source: str | Path, path: str | Path, frames_per_clip: int = 4) -> Path:
    """The contact sheet of the sample: the first clip of each action (train split first)."""
    from shapecast.retarget.contact_sheet import contact_sheet

    retargeter = Retargeter(cmu_skeleton(), builtin_map("cmu38"))
    clips, seen = [], set()
    for p in list_cmu_files(source):
        rig = read_cmu_rig(p)
        info = rig.meta
        if info["action"] not in seen:
            seen.add(info["action"])
            clips.append((f"{info['split']}/{p.stem}", rig, retargeter(rig)))
    return contact_sheet(clips, path, frames_per_clip)
