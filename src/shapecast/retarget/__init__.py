"""Retargeting motion capture to SMPL-24: joint maps (shipped or inferred), the trunk's reference
from the motion, the quality report and its gate.

>>> from shapecast.retarget import read_rig, retarget, quality_report
>>> rig, result = retarget(read_rig("take.bvh"))      # the shipped map that fits the rig, else one inferred
>>> result.motion.save("take_smpl.npz"); quality_report(rig, result)["trunk_diff_deg"]
>>> from shapecast.retarget import load_motion
>>> motion, summary = load_motion("take.bvh")           # any motion file; a mocap rig retargeted, gated
"""

from shapecast.retarget import pack  # noqa: F401  (registers the bvh pack kind)
from shapecast.retarget.core import Retargeted, Retargeter, retarget
from shapecast.retarget.gate import gate_failures, load_gate
from shapecast.retarget.joint_map import JointMap, builtin_map, load_joint_map
from shapecast.retarget.load import load_motion
from shapecast.retarget.report import quality_report
from shapecast.retarget.sources import read_rig

__all__ = [
    "retarget",
    "Retargeter",
    "Retargeted",
    "JointMap",
    "load_joint_map",
    "builtin_map",
    "quality_report",
    "read_rig",
    "load_gate",
    "gate_failures",
    "load_motion",
]
