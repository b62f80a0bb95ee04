"""The rig zoo converted without a map, against the original takes' own conversions.

    .venv/bin/python benchmarks/bench_rigs.py [--frames N] [--markdown out.md]    # build, write, convert
    .venv/bin/python benchmarks/bench_rigs.py --write-only DIR [--frames N]       # build and write the zoo
    PYTHONPATH=OTHER/src .venv/bin/python benchmarks/bench_rigs.py --convert-only DIR --markdown out.md

The zoo (``shapecast.retarget.zoo``: 24 rigs, real takes of ../shared/data rewritten exactly into
the rigs production tools export) is written as BVH files plus ``zoo.json``. Each file is then read
and retargeted with no map (``shapecast.retarget.read_rig`` + ``retarget``), and each original take
(the same frames) with its own shipped map: the expected answer. ``--convert-only`` needs nothing
but the files and the public retargeting API, so any other code (an older commit's ``src`` on
PYTHONPATH) converts the same zoo: the before / after tables.

Per rig: the map found ("yes", or the refusal's first words; how many of the 24 SMPL joints it
drives from the joint the original's map names); the angle of R_ref^T R_zoo of every SMPL joint's
local rotation at every frame: the median of the per-joint medians, the worst joint's median and
the largest per-joint 90th percentile; the root path difference (largest |trans_zoo - trans_ref|
over the frames, cm); head height over the lower foot (median over frames, m) of the source take,
of its own conversion and of the zoo's; the trunk: the angle between the source's hip-centre ->
neck direction and its own conversion's, and the zoo conversion's (median over frames). Targets (issue 24): <= 2 deg
worst joint median, <= 1 cm root path.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES, smpl_joints_m
from shapecast.geometry.rotations import rotmat_to_rotvec, rotvec_to_rotmat
from shapecast.retarget import read_rig, retarget

_J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
_FEET = [_J[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
_HIPS = [_J["left_hip"], _J["right_hip"]]
REPO = Path(__file__).resolve().parents[1]


def _first_words(text, n: int) -> str:
    """The first ``n`` words of a message, without its long parenthesised lists (joint names)."""
    words = re.sub(r"\s*\([^()]{30,}\)", "", str(text)).replace("|", "/").split()
    return " ".join(words[:n]) + (" ..." if len(words) > n else "")


def _head_height_m(p: torch.Tensor) -> float:
    """(T, 24, 3) SMPL-layout joints (Y up) -> median over frames of head height over the lower foot."""
    return float((p[:, _J["head"], 1] - p[:, _FEET, 1].min(dim=1).values).median())


def _trunk_dirs(p: torch.Tensor) -> torch.Tensor:
    """(T, 24, 3) -> (T, 3) unit hip-centre -> neck directions."""
    d = p[:, _J["neck"]] - p[:, _HIPS].mean(dim=1)
    return d / d.norm(dim=-1, keepdim=True)


def _smpl_joints(motion) -> torch.Tensor:
    return smpl_joints_m(
        torch.as_tensor(motion.poses, dtype=torch.float64),
        motion.betas,
        torch.as_tensor(motion.trans, dtype=torch.float64),
    )


def _source_joints(rig, result) -> torch.Tensor:
    """The source rig's joints in the SMPL layout (T, 24, 3), SMPL axes (NaN where unmapped)."""
    _, pos = result.retargeter.source_fk(rig)
    out = torch.full((pos.shape[0], 24, 3), float("nan"), dtype=pos.dtype)
    for k, j in enumerate(result.retargeter.idx):
        if j is not None:
            out[:, k] = pos[:, j]
    return out


def reference(shared: Path, take: str, frames: tuple[int, int]) -> dict:
    """The original take's own conversion (its shipped map) and its source figures."""
    rig = read_rig(shared / take).slice(*frames)
    rig, result = retarget(rig)
    src = _source_joints(rig, result)
    return {
        "motion": result.motion,
        "smpl": _smpl_joints(result.motion),
        "source": src,
        "map": result.retargeter.joint_map.name,
    }


def compare(ref: dict, result, expected_map: dict[str, str]) -> dict:
    """The figures of one zoo conversion against the reference (see the module docstring)."""
    a = rotvec_to_rotmat(torch.as_tensor(ref["motion"].poses, dtype=torch.float64))
    b = rotvec_to_rotmat(torch.as_tensor(result.motion.poses, dtype=torch.float64))
    angle = torch.rad2deg(rotmat_to_rotvec(a.transpose(-1, -2) @ b).norm(dim=-1))  # (T, 24)
    medians = angle.median(dim=0).values
    worst = int(medians.argmax())
    smpl = _smpl_joints(result.motion)
    source = _trunk_dirs(ref["source"])
    trunk = [
        torch.rad2deg(torch.arccos((source * _trunk_dirs(p)).sum(-1).clamp(-1, 1))).median()
        for p in (ref["smpl"], smpl)
    ]
    joints = result.retargeter.joint_map.joints
    return {
        "agrees": sum(joints.get(k) == v for k, v in expected_map.items()),
        "median_deg": float(medians.median()),
        "worst_joint": SMPL_JOINT_NAMES[worst],
        "worst_median_deg": float(medians[worst]),
        "worst_p90_deg": float(torch.quantile(angle, 0.9, dim=0).max()),
        "root_cm": 100 * float(np.linalg.norm(result.motion.trans - ref["motion"].trans, axis=-1).max()),
        "head_m": (_head_height_m(ref["source"]), _head_height_m(ref["smpl"]), _head_height_m(smpl)),
        "trunk_deg": tuple(float(t) for t in trunk),
    }


def convert_zoo(folder: Path, shared: Path) -> list[dict]:
    """Every rig of ``folder/zoo.json`` converted without a map: one row each (a refusal is a row)."""
    manifest = json.loads((folder / "zoo.json").read_text())
    refs: dict[tuple, dict] = {}
    rows = []
    for entry in manifest:
        key = (entry["take"], tuple(entry["frames"]))
        if key not in refs:
            refs[key] = reference(shared, entry["take"], key[1])
        row = {k: entry[k] for k in ("name", "convention", "take", "frames", "unit", "up", "expected_map")}
        row["ref_map"] = refs[key]["map"]
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rig = read_rig(folder / entry["file"])
                row["joints"] = rig.skeleton.num_joints
                rig, result = retarget(rig)
            except Exception as e:  # noqa: BLE001 - a refusal (or a crash) of the code under test is a row
                problem = getattr(e, "problem", None)  # an InputError: the refusal, without the file's path
                row["refused"] = (
                    _first_words(problem, 22) if problem is not None else f"{type(e).__name__}: {_first_words(e, 22)}"
                )
                result = None
        row["warning"] = _first_words(str(caught[0].message).removeprefix(f"{entry['file']}: "), 10) if caught else ""
        if result is not None:
            row.update(compare(refs[key], result, entry["expected_map"]))
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def markdown(rows: list[dict], header: str) -> str:
    """The table (and a summary line) as markdown."""
    lines = [
        header,
        "",
        "| rig | take | unit, up | map found | map = expected | median deg | worst joint median deg | worst p90 deg "
        "| root path cm | head m (source / ref / zoo) | trunk deg (ref / zoo) | reader warning |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    met = 0
    for r in rows:
        take = f"{r['take'].rsplit('/', 1)[-1]} [{r['frames'][0]}:{r['frames'][1]}]"
        if "refused" in r:
            lines.append(
                f"| {r['name']} | {take} | {r['unit']}, {r['up']} | no: {r['refused']} | | | | | | | | {r['warning']} |"
            )
            continue
        ok = r["worst_median_deg"] <= 2 and r["root_cm"] <= 1
        met += ok
        head = " / ".join(f"{h:.2f}" for h in r["head_m"])
        trunk = " / ".join(f"{t:.1f}" for t in r["trunk_deg"])
        lines.append(
            f"| {r['name']} | {take} | {r['unit']}, {r['up']} | yes | {r['agrees']}/{len(r['expected_map'])} | "
            f"{r['median_deg']:.2f} | {r['worst_median_deg']:.1f} ({r['worst_joint']}) | {r['worst_p90_deg']:.1f} | "
            f"{r['root_cm']:.1f} | {head} | {trunk} | {r['warning']} |"
        )
    found = sum("refused" not in r for r in rows)
    lines += [
        "",
        f"{len(rows)} rigs: {found} converted without a map, {met} within the targets (worst joint median <= 2 deg, "
        "root path <= 1 cm).",
    ]
    return "\n".join(lines) + "\n"


def _code_version() -> str:
    import shapecast

    src = Path(shapecast.__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(src), "status", "--porcelain", "--", "."], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return str(src)
    return f"{src} at {rev}{' (with uncommitted changes)' if dirty else ''}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shared", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--frames", type=int, default=None, help="the first N frames of each take (default: all)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the zoo files (default: a temporary one)")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument(
        "--write-only", type=Path, default=None, metavar="DIR", help="build and write the zoo to DIR, convert nothing"
    )
    mode.add_argument("--convert-only", type=Path, default=None, metavar="DIR", help="convert the zoo written to DIR")
    args = ap.parse_args()
    if not args.shared.is_dir():
        raise SystemExit(f"{args.shared}: no ../shared/data here")

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.convert_only or args.write_only or args.out or Path(tmp)
        if args.convert_only is None:
            from shapecast.retarget.zoo import build_zoo, write_zoo

            t0 = time.perf_counter()
            zoo = build_zoo(args.shared, None if args.frames is None else slice(0, args.frames))
            write_zoo(folder, zoo)
            print(f"zoo: {len(zoo)} rigs written to {folder} in {time.perf_counter() - t0:.0f} s")
            if args.write_only is not None:
                return
        t0 = time.perf_counter()
        rows = convert_zoo(folder, args.shared)
        header = (
            f"Rig zoo without a map ({len(rows)} rigs of {folder}), converted by {_code_version()}; "
            f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.processor() or platform.machine()}, "
            f"{time.perf_counter() - t0:.0f} s."
        )
        text = markdown(rows, header)
    print(text)
    if args.markdown is not None:
        from shapecast.fileio import atomic_write_text

        atomic_write_text(args.markdown, text)


if __name__ == "__main__":
    main()
