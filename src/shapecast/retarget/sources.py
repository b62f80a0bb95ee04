"""Read any mocap file shapecast can retarget into a ``RigMotion``: BVH, ASF/AMC, CMU text."""

from __future__ import annotations

from pathlib import Path

from shapecast.data.motion import RigMotion
from shapecast.errors import InputError

__all__ = ["read_rig", "RIG_SUFFIXES", "MOCAP_SUFFIXES"]

MOCAP_SUFFIXES = (".bvh", ".amc")
"""The rig files of a mocap folder (``shapecast pack bvh``); CMU text packs as its own kind, ``cmu``."""
RIG_SUFFIXES = (*MOCAP_SUFFIXES, ".txt")


def read_rig(path: str | Path, asf: str | Path | None = None) -> RigMotion:
    """A motion file -> RigMotion. ``.bvh``; ``.amc`` with its ``asf`` (default: the subject's
    ``<subject>.asf`` beside it, or the only .asf there); ``.txt``: CMU exponential-map text."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from shapecast.data.formats.bvh import read_bvh

        return read_bvh(path)
    if suffix == ".amc":
        from shapecast.data.formats.asfamc import find_asf, read_asf_amc

        return read_asf_amc(asf if asf is not None else find_asf(path), path)
    if suffix == ".txt":
        from shapecast.retarget.sample import cmu_rig_motion

        return cmu_rig_motion(path)[0]
    raise InputError(f"cannot retarget {suffix or 'suffix-less'} files (known: {', '.join(RIG_SUFFIXES)})", path)
