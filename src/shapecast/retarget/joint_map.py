"""Joint maps: which source-rig joint drives each SMPL-24 joint, read from YAML.

A map file (see the shipped ones in ``retarget/maps/``)::

    name: cmu_bvh30
    description: CMU BVH conversions, 30 joints (Hips, LHipJoint, LeftUpLeg ...)
    base: cmu38              # optional: start from a shipped map, override some joints below
    up: y                    # the rig world's up axis (x, y, z, optionally signed)
    length_unit_m: 0.056444  # optional: metres per file length unit (BVH files carry no unit)
    reference: rest          # optional: the rig's rest pose is the standing body (default: derive
                             # the trunk's reference from each clip's standing frames)
    joints:                  # SMPL joint name -> source joint name
      pelvis: Hips
      left_hip: LeftUpLeg
      ...

SMPL joints left out keep their rest orientation relative to their parent. Pelvis, hips, knees
and ankles must be mapped: they carry the root and the legs that scale the translation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from shapecast.body.smpl import SMPL_JOINT_NAMES
from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text, read_yaml
from shapecast.geometry.skeleton import Skeleton

__all__ = [
    "JointMap",
    "load_joint_map",
    "save_joint_map",
    "map_summary",
    "builtin_map",
    "builtin_map_names",
    "detect_map",
    "REQUIRED_SMPL_JOINTS",
]

MAPS_DIR = Path(__file__).with_name("maps")
REQUIRED_SMPL_JOINTS = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle")


@dataclass(frozen=True)
class JointMap:
    """name; joints: SMPL joint name -> source joint name; up: rig world up axis (or None: the
    reader's); length_unit_m: metres per file length unit (or None: the reader's); reference:
    "rest" where the rig's rest pose is known to be the standing body, "motion" or None (the
    default: from the clip's standing frames, ``retarget.reference``); path: the file."""

    name: str
    joints: dict[str, str]
    up: str | None = None
    length_unit_m: float | None = None
    reference: str | None = None
    description: str = ""
    path: str | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        unknown = [k for k in self.joints if k not in SMPL_JOINT_NAMES]
        if unknown:
            raise InputError(
                f"joint map: {', '.join(unknown)} are not SMPL joints (known: {', '.join(SMPL_JOINT_NAMES)})", self.path
            )
        missing = [k for k in REQUIRED_SMPL_JOINTS if k not in self.joints]
        if missing:
            raise InputError(f"joint map must map {', '.join(missing)}", self.path)
        targets = list(self.joints.values())
        doubled = sorted({t for t in targets if targets.count(t) > 1})
        if doubled:
            raise InputError(f"joint map drives several SMPL joints from {', '.join(doubled)}", self.path)
        if self.length_unit_m is not None and not self.length_unit_m > 0:
            raise InputError(f"joint map: length_unit_m must be > 0, got {self.length_unit_m}", self.path)
        if self.reference not in (None, "motion", "rest"):
            raise InputError(f"joint map: reference must be motion or rest, got {self.reference!r}", self.path)

    def indices(self, skeleton: Skeleton) -> list[int | None]:
        """(24,) source joint index per SMPL joint (None where unmapped). A map naming a joint
        the skeleton lacks raises InputError listing them."""
        names = set(skeleton.joint_names)
        missing = [src for src in self.joints.values() if src not in names]
        if missing:
            raise InputError(
                f"joint map {self.name!r} names {', '.join(repr(m) for m in missing)}, which the skeleton "
                f"({skeleton.num_joints} joints: {', '.join(skeleton.joint_names[:8])}, ...) does not have",
                self.path,
            )
        return [skeleton.index(self.joints[k]) if k in self.joints else None for k in SMPL_JOINT_NAMES]

    def matches(self, skeleton: Skeleton) -> bool:
        return all(src in skeleton.joint_names for src in self.joints.values())


def _parse(data, path: str | None) -> JointMap:
    if isinstance(data, dict) and data.get("base") is not None:
        base = builtin_map(str(data["base"]))  # a map that differs from a shipped one only in a few joints
        data = {
            "up": base.up,
            "length_unit_m": base.length_unit_m,
            "reference": base.reference,
            **data,
            "joints": {**base.joints, **(data.get("joints") or {})},
        }
    if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
        raise InputError("joint map must be a YAML mapping with a 'joints' mapping (SMPL joint: source joint)", path)
    joints = {str(k): str(v) for k, v in data["joints"].items() if v is not None}
    unit = data.get("length_unit_m")
    try:
        unit = None if unit is None else float(unit)
    except (TypeError, ValueError):
        raise InputError(f"joint map: length_unit_m must be a number, got {unit!r}", path) from None
    up = data.get("up")
    if up is not None and str(up).strip().lower().lstrip("+-") not in ("x", "y", "z"):
        raise InputError(f"joint map: up must be x, y or z (optionally signed), got {up!r}", path)
    known = {"name", "joints", "up", "length_unit_m", "reference", "description", "base"}
    reference = data.get("reference")
    return JointMap(
        name=str(data.get("name") or (Path(path).stem if path else "map")),
        joints=joints,
        up=None if up is None else str(up).strip().lower(),
        length_unit_m=unit,
        reference=None if reference is None else str(reference),
        description=str(data.get("description", "")),
        path=path,
        extra={k: v for k, v in data.items() if k not in known},
    )


def load_joint_map(path: str | Path) -> JointMap:
    """Read a user's YAML joint map; unreadable or malformed files raise InputError."""
    path = Path(path)
    return _parse(read_yaml(path, "joint map"), str(path))


def builtin_map_names() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in MAPS_DIR.glob("*.yaml")))


@cache
def builtin_map(name: str) -> JointMap:
    """One of the shipped maps: ``cmu38``, ``cmu_asf``, ``cmu_bvh30``, ``cmu_bvh30b``, ``salsa42``, ``smpl24``."""
    path = MAPS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise InputError(f"no built-in joint map {name!r}; shipped: {', '.join(builtin_map_names())}")
    return load_joint_map(path)


def detect_map(rig, path: str | None = None) -> JointMap:
    """The shipped map whose source joints all exist in ``rig``'s skeleton (a ``RigMotion`` or a bare
    ``Skeleton``; the most specific map first); where none fits, the map inferred from the rig's
    tree, bone lengths, names and motion (``shapecast.retarget.infer_map``), which raises
    InputError where it cannot decide."""
    skeleton = rig if isinstance(rig, Skeleton) else rig.skeleton
    candidates = [builtin_map(n) for n in builtin_map_names()]
    fitting = [m for m in candidates if m.matches(skeleton)]
    if not fitting:
        from shapecast.retarget.infer_map import infer_map

        return infer_map(rig, path)
    return max(fitting, key=lambda m: len(m.joints))


def save_joint_map(joint_map: JointMap, path: str | Path) -> Path:
    """Write ``joint_map`` as the YAML that ``load_joint_map`` reads back (SMPL joint order)."""
    import yaml

    data: dict = {"name": joint_map.name}
    if joint_map.description:
        data["description"] = joint_map.description
    if joint_map.up is not None:
        data["up"] = joint_map.up
    if joint_map.length_unit_m is not None:
        data["length_unit_m"] = joint_map.length_unit_m
    if joint_map.reference is not None:
        data["reference"] = joint_map.reference
    data["joints"] = {k: joint_map.joints[k] for k in SMPL_JOINT_NAMES if k in joint_map.joints}
    atomic_write_text(path, yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100))
    return Path(path)


def map_summary(joint_map: JointMap) -> str:
    """One line naming the map and, for an inferred one, every SMPL joint's source joint and why
    that reading of the rig won."""
    if not joint_map.extra.get("inferred"):
        where = "shipped" if joint_map.path and Path(joint_map.path).parent == MAPS_DIR else joint_map.path or "given"
        return f"joint map {joint_map.name} ({where})"
    pairs = ", ".join(f"{k}={joint_map.joints[k]}" for k in SMPL_JOINT_NAMES if k in joint_map.joints)
    why = joint_map.extra.get("why")
    return f"joint map inferred from the rig's tree, names and motion (up {joint_map.up}): {pairs}" + (
        f"; chosen: {why}" if why else ""
    )
