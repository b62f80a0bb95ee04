"""``shapecast pack KIND SOURCE -o data.h5``: pack a dataset into one HDF5 store."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

import shapecast.retarget.pack  # noqa: F401  (registers the bvh kind)
from shapecast.cli._console import warn
from shapecast.cli._options import Quiet
from shapecast.data.packing import pack, pack_kinds

_console = Console(stderr=True)


def _kinds_help() -> str:
    return "Kinds: " + "; ".join(f"{name}: {k.description}" for name, k in pack_kinds().items()) + "."


def pack_command(
    kind: str = typer.Argument(..., help="Dataset kind (amass, thesis, h36m, cmu, ...)."),
    source: Path = typer.Argument(..., help="Dataset folder (or file for thesis / single files)."),
    output: Path = typer.Option(..., "-o", "--output", help="Store to write (.h5)."),
    fps: float | None = typer.Option(
        None,
        "--fps",
        help="Target frame rate (default: the kind's benchmark rate; h36m/amass 25, thesis/cmu keep their own).",
    ),
    split: str = typer.Option(
        "default",
        "--split",
        help="Split scheme: default, or mao (h36m/thesis: train S1,S6-S9, val S11, test S5), or dlow (h36m: train "
        "S1,S5-S8, test S9,S11; the stochastic protocol), or all (any kind: every sequence in one split 'all').",
    ),
    stats: str = typer.Option("train", "--stats", help="Normalisation statistics over 'train' or 'all' (the thesis)."),
    representation: str = typer.Option(
        "default",
        "--representation",
        help="default (the files' own values), or joints for h36m / cmu: per frame the joint positions in mm by FK "
        "with the global rotation and translation zeroed (h36m_joints66: 22 joints; cmu_joints75: 25 joints), as the "
        "3D-joint papers; or h36m_joints48 / cmu_joints48: 16 joints relative to the root, global rotation kept, as "
        "the stochastic protocol (docs/diverse.md).",
    ),
    compression: str = typer.Option(
        "none",
        "--compression",
        help="none, lzf (h5py only) or gzip / gzip:LEVEL; motion compresses only to ~0.9 of its size.",
    ),
    joint_map: Path | None = typer.Option(
        None,
        "--map",
        help="bvh: a YAML joint map for the files of its rig (the others: the shipped map that fits, else one "
        "inferred per rig).",
    ),
    gate: Path | None = typer.Option(
        None,
        "--gate",
        help="bvh: a YAML file overriding the gate's thresholds; files whose conversion fails it are skipped.",
    ),
    quiet: Quiet = False,
) -> None:
    """Pack a dataset into a store (see docs/architecture.md for the schema)."""
    options = {}
    if joint_map is not None:
        from shapecast.retarget.joint_map import load_joint_map

        options["joint_map"] = load_joint_map(joint_map)
    if gate is not None:
        from shapecast.retarget.gate import load_gate

        options["gate"] = load_gate(gate)
    said: set[str] = set()

    def say(message: str) -> None:  # each distinct line once (an inferred joint map: once per rig)
        if message not in said:
            said.add(message)
            warn(message, _console)

    report = pack(
        kind,
        source,
        output,
        fps=fps,
        split=split,
        stats=stats,
        compression=compression,
        representation=representation,
        progress=not quiet,
        warn=say,
        options=options,
    )
    splits = ", ".join(f"{k} {v}" for k, v in sorted(report.split_sizes.items())) or "none"
    rate = report.source_frames / max(report.seconds, 1e-9)
    skipped = f"; skipped {len(report.skipped)} file(s), each warned above" if report.skipped else ""
    print(
        f"wrote {report.output} ({report.representation}): {report.sequences} sequences, {report.frames} frames at "
        f"{report.fps:g} fps (splits: {splits}) in {report.seconds:.1f} s, {rate:,.0f} source frames/s{skipped}"
    )


def register(app: typer.Typer) -> None:
    app.command(
        "pack", help="Pack a dataset (" + ", ".join(pack_kinds()) + ") into one HDF5 store.", epilog=_kinds_help()
    )(pack_command)
