"""Acclaim ASF skeletons + AMC motions (the CMU mocap originals) -> ``RigMotion``.

ASF: ``:units`` (``length`` L: one file unit is 1/L inch, the Acclaim/Vicon base unit; ``angle``
deg or rad), ``:root`` (``order`` of the AMC root values, e.g. TX TY TZ RX RY RZ; ``axis`` order
of the ``orientation`` angles; ``position``), ``:bonedata`` (per bone: ``direction``, ``length``,
``axis a b c ORDER``, ``dof``), ``:hierarchy``. AMC: a frame number line, then one line per bone
with its dof values in the ``dof`` order.

Conventions (Acclaim): Euler angles turn about fixed axes in the order written, the first applied
first, so ``axis a b c XYZ`` (a, b, c about x, y, z) is C = Rz(c) Ry(b) Rx(a) and ``dof rx ry rz``
is M = Rz Ry Rx (root: the R* of its ``order`` line likewise); a bone's global
rotation is W = W_parent C M C^-1, and its bone vector is W direction * length. In the generic
skeleton each bone is a joint at the bone's start (its parent's end) carrying that rotation,
named after the bone; a leaf bone also gets a joint ``<bone>_end`` at its tip - the layout of
the CMU-38 skeleton. Bones without dofs stay still; every frame must give every bone with dofs.
AMC has no frame rate: CMU's is 120 Hz (``fps``). Line endings LF or CRLF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from shapecast.data.formats.rig import euler_rotmats_deg
from shapecast.data.motion import RigMotion
from shapecast.errors import InputError
from shapecast.geometry.skeleton import Skeleton

__all__ = ["AsfSkeleton", "read_asf", "read_amc", "read_asf_amc", "find_asf", "CMU_AMC_FPS"]

CMU_AMC_FPS = 120.0
INCH_M = 0.0254
_ROT_DOFS = ("rx", "ry", "rz")


class AsfBone:
    __slots__ = ("name", "direction", "length", "axis_deg", "axis_order", "dofs", "parent")

    def __init__(self, name: str):
        self.name = name
        self.direction = np.zeros(3)
        self.length = 0.0
        self.axis_deg = np.zeros(3)
        self.axis_order = "XYZ"
        self.dofs: list[str] = []
        self.parent = ""


class AsfSkeleton:
    """A parsed ASF: bones (root first, parents before children), units and the root's fields."""

    def __init__(
        self,
        path: Path,
        bones: dict[str, AsfBone],
        unit_m: float,
        degrees: bool,
        root_order: list[str],
        root: AsfBone,
        root_position: np.ndarray,
    ):
        self.path = path
        self.bones = bones
        self.unit_m = unit_m
        self.degrees = degrees
        self.root_order = root_order
        self.root = root
        self.root_position = root_position

    def _to_deg(self, values: np.ndarray) -> np.ndarray:
        return values if self.degrees else np.degrees(values)

    def axis_rotmat(self, bone: AsfBone) -> torch.Tensor:
        """(3, 3) C of a bone: its ``axis`` angles applied in the written order."""
        angles = self._to_deg(bone.axis_deg)
        order = bone.axis_order.upper()
        return euler_rotmats_deg(order[::-1], torch.as_tensor(angles[["XYZ".index(a) for a in order[::-1]]]))

    def skeleton(self) -> tuple[Skeleton, list[str | None]]:
        """Generic skeleton (metres) and, per joint, the bone whose rotation it carries (None: end joints)."""
        names, parents, offsets, carries = ["root"], [-1], [self.root_position * self.unit_m], ["root"]
        index = {"root": 0}
        for bone in self.bones.values():
            if bone.name == "root":
                continue
            p = index[bone.parent]
            parent_bone = self.bones[bone.parent]
            names.append(bone.name)
            parents.append(p)
            offsets.append(parent_bone.direction * parent_bone.length * self.unit_m)
            carries.append(bone.name)
            index[bone.name] = len(names) - 1
        for bone in self.bones.values():
            if bone.name != "root" and not any(b.parent == bone.name for b in self.bones.values()):
                names.append(f"{bone.name}_end")
                parents.append(index[bone.name])
                offsets.append(bone.direction * bone.length * self.unit_m)
                carries.append(None)
        order = _topological(parents)
        remap = {old: new for new, old in enumerate(order)}
        skeleton = Skeleton(
            self.path.stem,
            tuple(names[i] for i in order),
            tuple(-1 if parents[i] < 0 else remap[parents[i]] for i in order),
            np.stack([offsets[i] for i in order]),
            {"format": "asf"},
        )
        return skeleton, [carries[i] for i in order]


def _topological(parents: list[int]) -> list[int]:
    """Depth-first order (parents before children, siblings in file order)."""
    kids: dict[int, list[int]] = {}
    for i, p in enumerate(parents):
        kids.setdefault(p, []).append(i)
    out, stack = [], [0]
    while stack:
        i = stack.pop()
        out.append(i)
        stack.extend(reversed(kids.get(i, [])))
    return out


def _lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror})", path) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    # Acclaim: commas and parentheses are whitespace (the "limits (-160.0 20.0)" lines).
    text = text.replace(",", " ").replace("(", " ").replace(")", " ")
    return [ln.split("#", 1)[0].strip() for ln in text.replace("\r\n", "\n").replace("\r", "\n").split("\n")]


def _floats(parts: list[str], n: int, what: str, path: Path) -> np.ndarray:
    try:
        values = np.array([float(v) for v in parts[:n]])
    except ValueError:
        raise InputError(f"{what}: expected {n} numbers, got {' '.join(parts)!r}", path) from None
    if values.size != n or not np.isfinite(values).all():
        raise InputError(f"{what}: expected {n} finite numbers, got {' '.join(parts)!r}", path)
    return values


def read_asf(path: str | Path, unit_m: float | None = None) -> AsfSkeleton:
    """Parse an ASF file; ``unit_m`` overrides metres per file unit (default 0.0254 / length)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("ASF skeleton file not found", path)
    lines = _lines(path)
    if not any(ln.lower().startswith(":bonedata") for ln in lines):
        raise InputError("not an ASF skeleton (no :bonedata section)", path)
    section = ""
    length_scale, degrees = 1.0, True
    root = AsfBone("root")
    root_order = ["TX", "TY", "TZ", "RX", "RY", "RZ"]
    root_position = np.zeros(3)
    bones: dict[str, AsfBone] = {"root": root}
    bone: AsfBone | None = None
    hierarchy: list[list[str]] = []
    for ln in lines:
        if not ln:
            continue
        if ln.startswith(":"):
            parts = ln[1:].split()
            section = parts[0].lower()
            continue
        parts = ln.split()
        key = parts[0].lower()
        if section == "units":
            if key == "length":
                length_scale = float(_floats(parts[1:], 1, "units length", path)[0])
            elif key == "angle":
                if parts[1].lower() not in ("deg", "rad"):
                    raise InputError(f"ASF angle unit must be deg or rad, got {parts[1]!r}", path)
                degrees = parts[1].lower() == "deg"
        elif section == "root":
            if key == "order":
                root_order = [p.upper() for p in parts[1:]]
            elif key == "axis":
                root.axis_order = parts[1].upper()
            elif key == "position":
                root_position = _floats(parts[1:], 3, "root position", path)
            elif key == "orientation":
                root.axis_deg = _floats(parts[1:], 3, "root orientation", path)
        elif section == "bonedata":
            if key == "begin":
                bone = AsfBone("")
            elif key == "end":
                if bone is None or not bone.name:
                    raise InputError("ASF bone without a name", path)
                bones[bone.name] = bone
                bone = None
            elif bone is not None:
                if key == "name":
                    bone.name = parts[1]
                elif key == "direction":
                    d = _floats(parts[1:], 3, f"bone {bone.name} direction", path)
                    scale = np.abs(d).max()  # divided out first: the norm of huge values overflows
                    bone.direction = d / scale / np.linalg.norm(d / scale) if scale > 0 else d
                elif key == "length":
                    bone.length = float(_floats(parts[1:], 1, f"bone {bone.name} length", path)[0])
                elif key == "axis":
                    bone.axis_deg = _floats(parts[1:], 3, f"bone {bone.name} axis", path)
                    bone.axis_order = parts[4].upper() if len(parts) > 4 else "XYZ"
                elif key == "dof":
                    bone.dofs = [p.lower() for p in parts[1:]]
        elif section == "hierarchy" and key not in ("begin", "end"):
            hierarchy.append(parts)
    for parts in hierarchy:
        parent = parts[0]
        if parent not in bones:
            raise InputError(f"ASF hierarchy names unknown bone {parent!r}", path)
        for child in parts[1:]:
            if child not in bones:
                raise InputError(f"ASF hierarchy names unknown bone {child!r}", path)
            bones[child].parent = parent
    orphans = [b.name for b in bones.values() if b.name != "root" and not b.parent]
    if orphans:
        raise InputError(f"ASF bones outside the hierarchy: {', '.join(orphans[:5])}", path)
    for b in bones.values():
        bad = [d for d in b.dofs if d not in _ROT_DOFS]
        if bad:
            raise InputError(f"ASF bone {b.name}: translation/length dofs {bad} are not supported", path)
        if sorted(set(b.axis_order)) != ["X", "Y", "Z"] or len(b.axis_order) != 3:
            raise InputError(f"ASF bone {b.name}: axis order {b.axis_order!r} is not a permutation of XYZ", path)
    if not length_scale > 0:
        raise InputError(f"ASF units length must be > 0, got {length_scale}", path)
    unit = unit_m if unit_m is not None else INCH_M / length_scale
    ordered = {"root": root}
    for name in _bone_order(bones):
        ordered[name] = bones[name]
    return AsfSkeleton(path, ordered, unit, degrees, root_order, root, root_position)


def _bone_order(bones: dict[str, AsfBone]) -> list[str]:
    kids: dict[str, list[str]] = {}
    for b in bones.values():
        if b.name != "root":
            kids.setdefault(b.parent, []).append(b.name)
    out, stack = [], list(reversed(kids.get("root", [])))
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(reversed(kids.get(n, [])))
    return out


def read_amc(asf: AsfSkeleton, path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """AMC values: (root values (T, len(order)), {bone: (T, n_dofs)}, degrees)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("AMC motion file not found", path)
    lines = _lines(path)
    degrees = asf.degrees
    frames: list[dict[str, list[str]]] = []
    for ln in lines:
        if not ln:
            continue
        if ln.startswith(":"):
            flag = ln[1:].strip().upper()
            degrees = True if flag == "DEGREES" else False if flag == "RADIANS" else degrees
            continue
        parts = ln.split()
        if len(parts) == 1 and parts[0].isdigit():
            frames.append({})
            continue
        if not frames:
            raise InputError(f"AMC data before the first frame number: {ln[:40]!r}", path)
        if parts[0] in frames[-1]:  # two frames run together: the number between them is lost
            raise InputError(f"frame {len(frames)} gives {parts[0]} twice (a frame number is missing or damaged)", path)
        frames[-1][parts[0]] = parts[1:]
    if not frames:
        raise InputError("AMC file has no frames", path)
    t = len(frames)
    root = np.zeros((t, len(asf.root_order)))
    values = {b.name: np.zeros((t, len(b.dofs))) for b in asf.bones.values() if b.name != "root" and b.dofs}
    for i, frame in enumerate(frames):
        for name, vals in frame.items():
            if name == "root":
                root[i] = _floats(vals, len(asf.root_order), f"frame {i + 1} root", path)
            elif name in values:
                values[name][i] = _floats(vals, values[name].shape[1], f"frame {i + 1} bone {name}", path)
            elif name not in asf.bones:
                raise InputError(f"frame {i + 1}: bone {name!r} is not in the ASF skeleton {asf.path.name}", path)
        missing = [n for n in ("root", *values) if n not in frame]
        if missing:
            raise InputError(f"frame {i + 1} lacks {', '.join(missing[:3])} (truncated file?)", path)
    return root, values, degrees


def read_asf_amc(
    asf_path: str | Path, amc_path: str | Path, fps: float = CMU_AMC_FPS, unit_m: float | None = None
) -> RigMotion:
    """ASF + AMC -> RigMotion (metres, column-convention local rotations, world Y up)."""
    asf = read_asf(asf_path, unit_m)
    root_vals, bone_vals, degrees = read_amc(asf, amc_path)
    to_deg = (lambda v: v) if degrees else np.degrees
    skeleton, carries = asf.skeleton()
    t = root_vals.shape[0]
    rot = torch.eye(3, dtype=torch.float64).repeat(t, skeleton.num_joints, 1, 1)
    for j, bone_name in enumerate(carries):
        if bone_name is None:
            continue
        bone = asf.bones[bone_name]
        if bone_name == "root":
            axes = [c[1].lower() for c in asf.root_order if c.upper().startswith("R")]
            angles = to_deg(root_vals[:, [i for i, c in enumerate(asf.root_order) if c.upper().startswith("R")]])
        elif bone.dofs:
            axes, angles = [d[1] for d in bone.dofs], to_deg(bone_vals[bone_name])
        else:
            continue
        # Written order = application order: the matrix product runs the other way.
        m = euler_rotmats_deg("".join(axes[::-1]), torch.as_tensor(angles[:, ::-1].copy()))
        c = asf.axis_rotmat(bone)
        rot[:, j] = c @ m @ c.T
    pos = np.zeros((t, 3))
    for i, c in enumerate(asf.root_order):
        if c.upper().startswith("T"):
            pos[:, "XYZ".index(c[1].upper())] = root_vals[:, i]
    meta = {"file_unit_m": asf.unit_m, "asf": str(asf_path), "joint_map": "cmu_asf", "bones": carries}
    return RigMotion(skeleton, rot, torch.as_tensor(pos * asf.unit_m), fps, "y", str(amc_path), meta)


def find_asf(amc_path: str | Path) -> Path:
    """The ASF of an AMC file: ``<subject>.asf`` beside ``<subject>_<trial>.amc``, else the only .asf there."""
    amc_path = Path(amc_path)
    subject = amc_path.stem.split("_")[0]
    candidate = amc_path.with_name(f"{subject}.asf")
    if candidate.is_file():
        return candidate
    found = sorted(amc_path.parent.glob("*.asf"))
    if len(found) == 1:
        return found[0]
    raise InputError(f"no {subject}.asf beside the AMC file (pass --asf)", amc_path)
