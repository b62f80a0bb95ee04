"""Read any mocap file shapecast can retarget into a ``RigMotion``: BVH, ASF/AMC, CMU text, through
the one format registry (``shapecast.data.formats``), with a joint map's length unit."""

from __future__ import annotations

from pathlib import Path

from shapecast.data.motion import RigMotion
from shapecast.retarget.joint_map import JointMap

__all__ = ["read_rig", "MOCAP_SUFFIXES"]

MOCAP_SUFFIXES = (".bvh", ".amc")
"""The rig files of a mocap folder (``shapecast pack bvh``); CMU text packs as its own kind, ``cmu``."""


def read_rig(path: str | Path, joint_map: JointMap | None = None, asf: str | Path | None = None) -> RigMotion:
    """A motion file -> RigMotion, its format found by content; lengths in ``joint_map``'s
    ``length_unit_m`` where it gives one; ``asf``: the skeleton of an ``.amc`` take (default: the
    subject's ``<subject>.asf`` beside it, or the only .asf there)."""
    from shapecast.data.formats import read_rig as read

    return read(path, unit_m=None if joint_map is None else joint_map.length_unit_m, asf=asf)
