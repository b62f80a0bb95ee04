"""Any motion file as the motion a model or the renderer reads: a mocap rig (BVH, ASF/AMC) is
retargeted to SMPL on the way, with the joint map that fits or the inferred one, and must pass the
gate (``retarget.gate``); every other format is read as it is (``data.formats.read_any``)."""

from __future__ import annotations

from pathlib import Path

from shapecast.data.formats import read_any
from shapecast.data.motion import MotionBase
from shapecast.errors import InputError
from shapecast.retarget.core import retarget
from shapecast.retarget.gate import Gate, gate_failures, load_gate, summary_line
from shapecast.retarget.joint_map import JointMap
from shapecast.retarget.report import quality_report

__all__ = ["load_motion"]


def load_motion(
    path: str | Path, sequence: str | None = None, joint_map: JointMap | None = None, gate: Gate | None = None
) -> tuple[MotionBase, str | None]:
    """(the motion in ``path``, None), or for a mocap rig (its SMPL conversion, source the file
    given; a one-line quality summary); a conversion past the gate raises InputError with its figures."""
    motion = read_any(path, sequence=sequence)
    if motion.representation is not None:
        return motion, None
    rig, result = retarget(motion, joint_map)
    report = quality_report(rig, result)
    failures = gate_failures(report, gate if gate is not None else load_gate())
    if failures:
        raise InputError(
            f"its conversion to SMPL ({report['joint_map']} joint map) failed the gate: {'; '.join(failures)}; "
            "check the map with shapecast convert FILE -o x.npz --save-map map.yaml (and give one with --map)",
            path,
        )
    return result.motion.replace(source=str(path)), summary_line(report)
