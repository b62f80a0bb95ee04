"""The same take through two rigs: ``01_01`` from its ASF/AMC and from its BVH (whose frame 0 is an
added T-pose), both retargeted to SMPL; per SMPL joint, the angle between the two local rotations
(median and 90th percentile over the clip's frames, degrees) and the largest root path difference.

    .venv/bin/python benchmarks/rig_agreement.py [--shared ../shared/data] [--markdown out.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from shapecast.body.smpl import SMPL_JOINT_NAMES
from shapecast.data.formats.asfamc import read_asf_amc
from shapecast.data.formats.bvh import read_bvh
from shapecast.fileio import atomic_write_text
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.retarget.core import retarget


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shared", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args()
    amc = read_asf_amc(args.shared / "cmu-asfamc/01.asf", args.shared / "cmu-asfamc/01_01.amc")
    bvh = read_bvh(args.shared / "cmu-bvh/01_01.bvh")
    n = min(amc.num_frames, bvh.num_frames - 1)
    a = retarget(amc.slice(0, n))[1].motion
    b = retarget(bvh.slice(1, n + 1))[1].motion
    ra = rotvec_to_rotmat(torch.as_tensor(a.poses, dtype=torch.float64))
    rb = rotvec_to_rotmat(torch.as_tensor(b.poses, dtype=torch.float64))
    cos = (((ra.transpose(-1, -2) @ rb).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    deg = torch.rad2deg(torch.arccos(cos)).numpy()
    lines = [
        f"01_01: {n} frames at 120 Hz, ASF/AMC vs BVH",
        "",
        "| SMPL joint | median deg | p90 deg |",
        "|---|---|---|",
    ]
    for k, name in enumerate(SMPL_JOINT_NAMES):
        lines.append(f"| {name} | {np.median(deg[:, k]):.3f} | {np.quantile(deg[:, k], 0.9):.3f} |")
    lines += ["", f"root path: largest difference {1000 * np.abs(a.trans - b.trans).max():.3f} mm"]
    print("\n".join(lines))
    if args.markdown:
        atomic_write_text(args.markdown, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
