"""Retargeting motion capture to SMPL-24: joint maps, rest alignment, the quality report.

>>> from shapecast.retarget import read_rig, retarget, quality_report
>>> rig, result = retarget(read_rig("131_01.bvh"))      # the shipped map that fits the rig
>>> result.motion.save("131_01_smpl.npz"); quality_report(rig, result)["limb_mean_deg"]
"""

from shapecast.retarget.core import Retargeted, Retargeter, retarget
from shapecast.retarget.joint_map import JointMap, builtin_map, load_joint_map
from shapecast.retarget.report import quality_report
from shapecast.retarget.sources import read_rig

__all__ = ["retarget", "Retargeter", "Retargeted", "JointMap", "load_joint_map", "builtin_map", "quality_report", "read_rig"]
