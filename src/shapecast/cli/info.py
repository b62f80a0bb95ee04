"""``shapecast info FILE``: what a motion file or store holds."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from shapecast.data.formats import SkeletonMotion, detect_format, iter_sequences, read_any
from shapecast.data.motion import Motion, RigMotion
from shapecast.data.store import Store

_out = Console()


def _motion_rows(kind: str, motion: Motion | SkeletonMotion) -> list[tuple[str, str]]:
    rows = [
        ("kind", kind),
        ("frames", str(motion.num_frames)),
        ("fps", f"{motion.fps:g}"),
        ("duration", f"{motion.duration_s:.2f} s"),
    ]
    if motion.representation == Motion.representation:
        rows += [
            ("representation", "smpl72"),
            ("joints", "24 (SMPL)"),
            ("betas", np.array2string(motion.betas, precision=3, max_line_width=200)),
            ("gender", motion.gender),
        ]
        if motion.predicted_from is not None:
            rows.append(("predicted from", f"frame {motion.predicted_from}"))
    else:
        rows += [
            ("representation", motion.representation),
            ("joints", f"{motion.num_joints} ({motion.rep.skeleton_name})"),
            ("betas", "none (fixed skeleton)"),
        ]
        if motion.subaction:
            rows.append(("subaction", motion.subaction))
    rows += [("subject", motion.subject or "-"), ("action", motion.action or "-"), ("source", motion.source or "-")]
    return rows


def _rig_rows(kind: str, rig: RigMotion) -> list[tuple[str, str]]:
    sk = rig.skeleton
    return [
        ("kind", kind),
        ("frames", str(rig.num_frames)),
        ("fps", f"{rig.fps:g}"),
        ("duration", f"{rig.duration_s:.2f} s"),
        ("joints", f"{sk.num_joints} ({sk.name}: {', '.join(sk.joint_names[:4])}, ...)"),
        ("betas", "none (mocap rig: `shapecast convert` retargets it to SMPL)"),
        ("up axis", rig.up_axis),
        ("subject", str(rig.meta.get("subject", "-")) or "-"),
        ("action", str(rig.meta.get("action", "-")) or "-"),
        ("source", rig.source or "-"),
    ]


def _store_rows(path: Path) -> list[tuple[str, str]]:
    with Store(path) as s:
        frames = {n: s.num_frames(n) for n in s.sequence_names()}
        total = sum(frames.values())
        rows = [
            ("kind", f"store ({s.kind})"),
            ("representation", f"{s.representation} (D={s.feature_dim})"),
            ("skeleton", f"{s.skeleton_name} ({s.skeleton.num_joints} joints)"),
            *(
                [
                    (
                        "features",
                        f"{s.rep.num_joints} joint positions x y z (mm), FK of {s.rep.source} with the global "
                        "rotation and translation zeroed",
                    )
                ]
                if s.rep.is_positions
                else []
            ),
            ("fps", f"{s.fps:g}"),
            ("sequences", str(len(frames))),
            ("frames", f"{total} ({total / s.fps / 60:.1f} min)"),
        ]
        for split, names in sorted(s.splits.items()):
            n = sum(frames[x] for x in names)
            rows.append((f"split {split}", f"{len(names)} sequences, {n} frames"))
        rows.append(("stats over", f"{s.stats_over} ({int(s.constant_dims.sum())} constant columns)"))
        counts = Counter(s.attrs(n).get("action", "") for n in frames)
        rows.append(("actions", ", ".join(f"{a} ({counts.get(a, 0)})" for a in s.actions) or "-"))
        subjects = sorted({s.attrs(n).get("subject", "") for n in frames} - {""})
        if subjects:
            rows.append(("subjects", ", ".join(subjects)))
        names = list(frames)
        rows.append(("sequence names", ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")))
        if s.acknowledgement:
            rows.append(("acknowledgement", s.acknowledgement))
    return rows


def _multi_rows(kind: str, path: Path) -> list[tuple[str, str]]:
    """Summary of a multi-sequence file, read one sequence at a time."""
    count = frames = 0
    fps, joints = 0.0, ""
    subjects: set[str] = set()
    actions: set[str] = set()
    for _, m, _ in iter_sequences(path):
        count += 1
        frames += m.num_frames
        fps = m.fps
        joints = "24 (SMPL)" if m.representation == Motion.representation else str(m.num_joints)
        subjects.add(m.subject)
        actions.add(m.action)
    return [
        ("kind", kind),
        ("sequences", str(count)),
        ("frames", str(frames)),
        ("fps", f"{fps:g}"),
        ("duration", f"{frames / fps:.1f} s in all" if fps else "-"),
        ("joints", joints),
        ("subjects", ", ".join(sorted(subjects - {""})) or "-"),
        ("actions", ", ".join(sorted(actions - {""})) or "-"),
    ]


def info_command(path: Path = typer.Argument(..., help="Motion file or packed store.")) -> None:
    """Print kind, frames, fps, duration, joints, betas, subject and action of a file."""
    kind = detect_format(path)
    if kind == "store":
        rows = _store_rows(path)
    elif kind == "thesis":
        rows = _multi_rows(kind, path)
    else:
        motion = read_any(path)
        rows = _rig_rows(kind, motion) if motion.representation is None else _motion_rows(kind, motion)
    table = Table(title=str(path), show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column(overflow="fold")
    for key, value in rows:
        table.add_row(key, value)
    _out.print(table)


def register(app: typer.Typer) -> None:
    app.command("info")(info_command)
