"""``shapecast convert`` (a mocap file -> SMPL .npz with a quality report) and
``shapecast build-sample`` (the bundled CMU -> SMPL sample dataset)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from shapecast.cli._console import warn
from shapecast.cli._options import BundledStore, Quiet, StoreFps
from shapecast.errors import InputError
from shapecast.fileio import atomic_write_text
from shapecast.sample_data import CMU_SMPL

_console = Console()


def report_table(report: dict, title: str | None = None) -> Table:
    """The quality report as a rich table: per-bone rows, then the summary with the targets."""
    from shapecast.retarget.report import check_targets

    table = Table(title=title or f"retarget quality: {Path(report['source']).name} ({report['joint_map']} map)")
    table.add_column("bone (SMPL)")
    table.add_column("source")
    table.add_column("group")
    table.add_column("mean deg", justify="right")
    table.add_column("p99 deg", justify="right")
    table.add_column("at ref.", justify="right")
    table.add_column("moving", justify="right")
    for b in report["bones"]:
        table.add_row(
            b["bone"],
            b["source"],
            b["group"],
            f"{b['mean_deg']:.2f}",
            f"{b['p99_deg']:.2f}",
            f"{b['reference_deg']:.2f}",
            f"{b['moving_deg']:.2f}",
        )
    table.add_section()
    table.add_row("limbs", "", "", f"{report['limb_mean_deg']:.2f}", f"{report['limb_p99_deg']:.2f}")
    table.add_row(
        "torso/neck",
        "",
        "",
        f"{report['torso_mean_deg']:.2f}",
        f"{report['torso_p99_deg']:.2f}",
        "",
        f"{report['torso_moving_deg']:.2f}",
    )
    table.add_section()
    table.add_row(
        "skating cm/s (planted)",
        f"source {report['skate_source_cm_s']:.2f}",
        "",
        f"conv {report['skate_converted_cm_s']:.2f}",
        "",
    )
    table.add_row(
        "lowest sole cm",
        f"source {report['lowest_sole_source_cm']:.2f}",
        "",
        f"conv {report['lowest_sole_converted_cm']:.2f}",
        "",
    )
    table.add_row(
        "head height m",
        f"source {report['head_height_source_m']:.2f}",
        "",
        f"conv {report['head_height_converted_m']:.2f}",
        "",
    )
    table.add_row(
        "body (gate)",
        f"trunk {report['trunk_diff_deg']:.1f} deg",
        "",
        f"head {100 * report['head_height_diff']:.0f} %",
        f"path {report['root_path_cm']:.1f} cm",
    )
    table.add_row(
        "ground lift cm", f"max {report['ground_lift_max_cm']:.2f}", "", f"mean {report['ground_lift_mean_cm']:.2f}", ""
    )
    misses = check_targets(report)
    table.caption = "targets met" if not misses else "targets missed: " + "; ".join(misses)
    return table


def _json_default(value):
    if isinstance(value, float) and math.isnan(value):
        return None
    raise TypeError(type(value))


def convert_command(
    file: Path = typer.Argument(
        ..., help="Motion file: BVH, ASF/AMC (.amc; its .asf beside it or --asf), CMU exponential-map text (.txt)."
    ),
    output: Path = typer.Option(..., "-o", "--output", help="SMPL motion to write (.npz, AMASS-style keys)."),
    joint_map: Path | None = typer.Option(
        None,
        "--map",
        help="YAML joint map (SMPL joint: source joint); default: the shipped map that fits, else one inferred.",
    ),
    fps: float | None = typer.Option(None, "--fps", help="Output frame rate (default: the source's)."),
    report_path: Path | None = typer.Option(None, "--report", help="Write the quality report as JSON."),
    asf: Path | None = typer.Option(
        None, "--asf", help="ASF skeleton of an .amc file (default: <subject>.asf beside it)."
    ),
    sheet: Path | None = typer.Option(
        None, "--contact-sheet", help="Also draw source beside SMPL for 6 frames (PNG), to check a map by eye."
    ),
    betas: str = typer.Option(
        "zero",
        "--betas",
        help="SMPL shape: 'zero' (mean shape, translation scaled to its legs) or 'fit' (fitted to the source's bone "
        "lengths).",
    ),
    save_map: Path | None = typer.Option(
        None, "--save-map", help="Also write the joint map used (e.g. the inferred one) as YAML, for --map."
    ),
    reference: str | None = typer.Option(
        None,
        "--reference",
        help="Trunk reference: motion (the clip's standing frames, default) or rest (the rig's rest pose stands "
        "upright).",
    ),
    gate_file: Path | None = typer.Option(
        None,
        "--gate",
        help="YAML file overriding the gate's thresholds (trunk_deg, head_height, limb_deg, root_path_cm).",
    ),
    no_gate: bool = typer.Option(
        False, "--no-gate", help="Write the motion even where the conversion fails the gate (it still warns)."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Do not print the report table."),
) -> None:
    """Retarget a mocap file to SMPL-24 and report how well it carried over. Without --map, a
    shipped map that fits the rig is used, else one inferred from its tree, names and motion
    (printed, with why). A conversion whose body is not the source's (the gate) exits 2 and writes
    nothing."""
    import warnings

    from shapecast.data.resample import resample
    from shapecast.retarget.core import retarget
    from shapecast.retarget.gate import gate_failures, load_gate
    from shapecast.retarget.joint_map import load_joint_map, map_summary, save_joint_map
    from shapecast.retarget.report import quality_report
    from shapecast.retarget.sources import read_rig

    if fps is not None and not fps > 0:
        raise InputError(f"--fps must be > 0, got {fps}")
    if output.resolve() == file.resolve():
        raise InputError("the output would overwrite the input file; choose another --output", output)
    if betas not in ("zero", "fit"):
        raise InputError(f"--betas must be zero or fit, got {betas!r}")
    gate = load_gate(gate_file)
    jm = load_joint_map(joint_map) if joint_map is not None else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rig = read_rig(file, jm, asf=asf)
    for w in caught:
        warn(w.message, _console)
    rig, result = retarget(rig, jm, betas=None if betas == "zero" else "fit", reference=reference)
    used = result.retargeter.joint_map
    print(map_summary(used))
    if save_map is not None:
        save_joint_map(used, save_map)
        print(f"wrote {save_map}")
    report = quality_report(rig, result)
    print(report["reference"])
    if not quiet:
        _console.print(report_table(report))
    failures = gate_failures(report, gate)
    if failures and not no_gate:
        raise InputError(
            f"the converted body is not the source's (gate failed: {'; '.join(failures)}); nothing written. Check the "
            "map (--save-map, --map), or --no-gate",
            file,
        )
    for failure in failures:
        warn(f"gate failed, written anyway (--no-gate): {failure}", _console)
    motion = resample(result.motion, fps) if fps else result.motion
    motion.save(output)
    if report_path is not None:
        atomic_write_text(report_path, json.dumps(report, indent=1, default=_json_default) + "\n")
    if sheet is not None:
        from shapecast.retarget.contact_sheet import contact_sheet

        contact_sheet([(file.name, rig, result)], sheet, frames_per_clip=6)
    print(
        f"wrote {output}: {motion.num_frames} frames at {motion.fps:g} fps ({rig.num_frames} source frames at "
        f"{rig.fps:g})"
    )


SUMMARY_COLUMNS = (
    ("trunk_diff_deg", "trunk vs source deg", "{:.1f}"),
    ("head_height_diff", "head height vs source", "{:.1%}"),
    ("limb_mean_deg", "limb mean deg", "{:.2g}"),
    ("limb_p99_deg", "limb p99 deg", "{:.2g}"),
    ("torso_mean_deg", "torso mean deg", "{:.1f}"),
    ("torso_moving_deg", "torso moving deg", "{:.1f}"),
    ("skate_source_cm_s", "skate source cm/s", "{:.1f}"),
    ("skate_source_at_smpl_size_cm_s", "(at SMPL size)", "{:.1f}"),
    ("skate_converted_cm_s", "skate converted cm/s", "{:.1f}"),
    ("penetration_source_cm", "source below floor cm", "{:.1f}"),
    ("penetration_before_lift_cm", "below floor before lift cm", "{:.1f}"),
    ("ground_lift_mean_cm", "lift mean cm", "{:.1f}"),
    ("penetration_cm", "penetration cm", "{:.1f}"),
    ("head_height_source_m", "head source m", "{:.2f}"),
    ("head_height_converted_m", "head converted m", "{:.2f}"),
)


def retarget_report_command(
    files: list[Path] = typer.Argument(..., help="Motion files (BVH, AMC, CMU text) to convert and report on."),
    markdown: Path | None = typer.Option(None, "--markdown", help="Also write the table as Markdown."),
    reports: Path | None = typer.Option(None, "--json", help="Also write all reports as one JSON list."),
) -> None:
    """Quality-report summary of many conversions, one row per file, with the targets each misses."""
    from rich.progress import track

    from shapecast.retarget.core import retarget
    from shapecast.retarget.gate import gate_failures, load_gate
    from shapecast.retarget.report import TARGETS, check_targets, quality_report
    from shapecast.retarget.sources import read_rig

    gate = load_gate()
    rows = []
    for f in track(files, description="retarget", transient=True):
        rig, result = retarget(read_rig(f))
        rows.append(quality_report(rig, result))
    table = Table(title=f"retarget quality (targets: {TARGETS})")
    heads = ["file", "map", "frames"] + [h for _, h, _ in SUMMARY_COLUMNS] + ["misses", "gate"]
    for h in heads:
        table.add_column(h, overflow="fold")
    md = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    common = Path(os.path.commonpath([str(Path(f).resolve().parent) for f in files]))
    for r in rows:
        misses = check_targets(r)
        cells = [str(Path(r["source"]).resolve().relative_to(common)), r["joint_map"], str(r["frames"])] + [
            fmt.format(r[k]) for k, _, fmt in SUMMARY_COLUMNS
        ]
        cells.append("; ".join(m.split(" ")[0] for m in misses) or "-")
        cells.append("; ".join(gate_failures(r, gate)) or "pass")
        table.add_row(*cells)
        md.append("| " + " | ".join(cells) + " |")
    _console.print(table)
    if markdown is not None:
        atomic_write_text(markdown, "\n".join(md) + "\n")
    if reports is not None:
        atomic_write_text(reports, json.dumps(rows, indent=1, default=_json_default) + "\n")


def build_sample_command(
    source: Path = typer.Option(
        ...,
        "--source",
        help="CMU Li et al. 2018 folder (train/, test/); the ASF/AMC and BVH takes are looked for beside it.",
    ),
    output: BundledStore = CMU_SMPL,
    fps: StoreFps = 25.0,
    sheet: Path | None = typer.Option(
        None, "--contact-sheet", help="Also draw the contact sheet PNG (source beside SMPL)."
    ),
    extras: bool = typer.Option(
        True, "--extras/--no-extras", help="Also the ASF/AMC, BVH 131 and salsa takes beside the source folder (train)."
    ),
    quiet: Quiet = False,
) -> None:
    """Build the bundled sample dataset: every free CMU capture retargeted to canonical SMPL, packed as a store."""
    from shapecast.retarget.sample import build_sample, draw_sample_sheet

    if not source.is_dir():
        raise InputError("source folder not found", source)
    summary = build_sample(source, output, fps=fps, progress=not quiet, extras=extras)
    frames = ", ".join(f"{k} {v}" for k, v in summary["frames"].items())
    groups = ", ".join(f"{k} {v}" for k, v in summary["groups"].items())
    q = summary["quality_mean"]
    print(
        f"wrote {output}: {summary['sequences']} sequences ({frames} frames at {fps:g} fps; by source {groups}); mean "
        f"over clips: limbs {q['limb_mean_deg']:.2g} deg, torso {q['torso_mean_deg']:.1f} deg (moving "
        f"{q['torso_moving_deg']:.1f}), skating source {q['skate_source_cm_s']:.1f} / converted "
        f"{q['skate_converted_cm_s']:.1f} cm/s, penetration {q['penetration_cm']:.1f} cm"
    )
    if sheet is not None:
        draw_sample_sheet(source, sheet)
        print(f"wrote {sheet}")


def register(app: typer.Typer) -> None:
    app.command("convert", help="Retarget a BVH / ASF-AMC / CMU text file to SMPL (.npz) with a quality report.")(
        convert_command
    )
    app.command("retarget-report", help="Convert several mocap files and print one quality-summary row per file.")(
        retarget_report_command
    )
    app.command("build-sample", help="Build the bundled CMU -> SMPL sample dataset (make sample-data).")(
        build_sample_command
    )
