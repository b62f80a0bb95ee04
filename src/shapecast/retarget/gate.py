"""The gate of a conversion: a converted body that is not the source's body is never written.

The quality report (``retarget.report``) compares source and converted body globally, per frame:
the trunk's line, the head's height above the feet, the limbs' directions and the root path. A
conversion fails where one of them is past its threshold (``gate.yaml``; a user's YAML file may
override any key): ``shapecast convert`` exits 2 with the figures and writes nothing, ``shapecast
pack`` skips the file with one warning line and counts it in its summary, and commands that
retarget a mocap file on the way (predict, render, view, export) stop with the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path

from shapecast.errors import InputError
from shapecast.fileio import read_yaml

__all__ = ["Gate", "load_gate", "gate_failures", "summary_line", "GATE_FILE"]

GATE_FILE = Path(__file__).with_name("gate.yaml")


@dataclass(frozen=True)
class Gate:
    """Thresholds: trunk line difference (deg), relative head height difference, limb direction
    error (deg), root path difference (cm); each compares a median over frames (see ``gate.yaml``)."""

    trunk_deg: float
    head_height: float
    limb_deg: float
    root_path_cm: float


def _read(path: Path, what: str) -> dict:
    data = read_yaml(path, what) or {}
    if not isinstance(data, dict):
        raise InputError(f"{what} must be a YAML mapping of thresholds", path)
    known = {f.name for f in fields(Gate)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"{what}: unknown keys {', '.join(unknown)} (known: {', '.join(sorted(known))})", path)
    try:
        values = {k: float(v) for k, v in data.items()}
    except (TypeError, ValueError):
        raise InputError(f"{what}: thresholds must be numbers", path) from None
    if any(not v > 0 for v in values.values()):
        raise InputError(f"{what}: thresholds must be > 0", path)
    return values


def load_gate(path: str | Path | None = None) -> Gate:
    """The shipped thresholds, with those of the YAML file ``path`` (any subset of the keys) over them."""
    gate = Gate(**_read(GATE_FILE, "the shipped gate"))
    return gate if path is None else replace(gate, **_read(Path(path), "gate file"))


def gate_failures(report: dict, gate: Gate) -> list[str]:
    """What of ``report`` (``quality_report``) is past ``gate``, one phrase each (empty: it passes)."""
    out = []
    if report["trunk_diff_deg"] > gate.trunk_deg:
        out.append(
            f"trunk differs by {report['trunk_diff_deg']:.1f} deg (limit {gate.trunk_deg:g}; inclination source "
            f"{report['trunk_inclination_source_deg']:.1f}, converted {report['trunk_inclination_converted_deg']:.1f})"
        )
    if not math.isnan(report["head_height_diff"]) and report["head_height_diff"] > gate.head_height:
        out.append(
            f"head height differs by {100 * report['head_height_diff']:.0f} % (limit {100 * gate.head_height:g} %)"
        )
    if report["limb_mean_deg"] > gate.limb_deg:
        out.append(f"limbs point {report['limb_mean_deg']:.1f} deg off (limit {gate.limb_deg:g})")
    if report["root_path_cm"] > gate.root_path_cm:
        out.append(f"root path differs by {report['root_path_cm']:.1f} cm (limit {gate.root_path_cm:g})")
    return out


def summary_line(report: dict) -> str:
    """One line of a conversion's quality: the gate's figures and the limbs'."""
    head = "n/a" if math.isnan(report["head_height_diff"]) else f"{100 * report['head_height_diff']:.0f} %"
    return (
        f"retargeted {Path(report['source']).name or 'motion'} ({report['joint_map']}): trunk "
        f"{report['trunk_diff_deg']:.1f} deg, head height {head}, limbs {report['limb_mean_deg']:.2f} deg, root path "
        f"{report['root_path_cm']:.1f} cm; {report['reference']}"
    )
