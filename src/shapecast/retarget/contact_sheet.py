"""Contact sheet: source skeleton beside the converted SMPL skeleton, same view, a few frames per clip.

One row per clip, one panel per frame; in each panel the source rig (light colours) stands on the
left and the SMPL-24 skeleton (dark; left side blue, right side red) on the right, both drawn with the same
orthographic camera, on the same floor line, so a reader sees at a glance whether the pose, the
facing, the left/right sides and the ground contact carried over.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapecast.body.smpl import SMPL_JOINT_NAMES, SMPL_PARENTS
from shapecast.data.motion import RigMotion
from shapecast.fileio import save_figure
from shapecast.retarget.core import Retargeted
from shapecast.retarget.report import fk_positions

__all__ = ["contact_sheet", "view_project"]

_LEFT = {i for i, n in enumerate(SMPL_JOINT_NAMES) if n.startswith("left")}
_RIGHT = {i for i, n in enumerate(SMPL_JOINT_NAMES) if n.startswith("right")}


def view_project(points_m: np.ndarray, azimuth_deg: float) -> np.ndarray:
    """(..., 3) SMPL-axes points -> (..., 2) orthographic screen coordinates (right, up) for a camera
    turned ``azimuth_deg`` about the vertical from the front (+Z looking at -Z)."""
    a = np.radians(azimuth_deg)
    right = np.array([np.cos(a), 0.0, -np.sin(a)])
    return np.stack([points_m @ right, points_m[..., 1]], axis=-1)


def _source_sides(rt, parents: tuple[int, ...]) -> list[str]:
    """Side of each source joint ("l", "r" or ""): that of the nearest ancestor the map ties to an SMPL side."""
    tied = {j: ("l" if k in _LEFT else "r" if k in _RIGHT else "") for k, j in enumerate(rt.idx) if j is not None}
    sides = []
    for j, p in enumerate(parents):
        sides.append(tied[j] if j in tied else (sides[p] if p >= 0 else ""))
    return sides


_COLORS = {"l": "tab:blue", "r": "tab:red", "": "0.15"}
_SOURCE_COLORS = {"l": "#8fb8de", "r": "#e8a0a0", "": "0.55"}


def _pelvis_heading_deg(rotmat: np.ndarray) -> float:
    fwd = rotmat @ np.array([0.0, 0.0, 1.0])
    return float(np.degrees(np.arctan2(fwd[0], fwd[2])))


def contact_sheet(
    clips: list[tuple[str, RigMotion, Retargeted]], path: str | Path, frames_per_clip: int = 4, dpi: int = 80
) -> Path:
    """clips: (label, source rig motion, its conversion) -> PNG at ``path``. Frames are evenly
    spaced; the camera looks at each frame's body 30 degrees off its facing, so poses read well."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, cols = len(clips), frames_per_clip
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.5 * rows), squeeze=False)
    for r, (label, rig, result) in enumerate(clips):
        rt = result.retargeter
        src_p, smpl_g, smpl_p = (x.numpy() for x in fk_positions(rig, result))
        src_sides = _source_sides(rt, rig.skeleton.parents)
        picks = np.linspace(0, rig.num_frames - 1, cols + 2)[1:-1].round().astype(int)
        for c, t in enumerate(picks):
            ax = axes[r, c]
            az = _pelvis_heading_deg(smpl_g[t, 0]) + 30.0
            src = src_p[t] - src_p[t, rt.idx[0]] * [1, 0, 1]
            smpl = smpl_p[t] - smpl_p[t, 0] * [1, 0, 1]
            s2, m2 = view_project(src, az), view_project(smpl, az)
            s2[:, 0] -= 0.45
            m2[:, 0] += 0.45
            for j, p in enumerate(rig.skeleton.parents):
                if p >= 0:
                    ax.plot(*s2[[p, j]].T, color=_SOURCE_COLORS[src_sides[j]], lw=1.6, solid_capstyle="round")
            for j, p in enumerate(SMPL_PARENTS):
                if p >= 0:
                    side = "l" if j in _LEFT else "r" if j in _RIGHT else ""
                    ax.plot(*m2[[p, j]].T, color=_COLORS[side], lw=2.0, solid_capstyle="round")
            ax.axhline(0.0, color="0.7", lw=0.8)
            ax.set_xlim(-1.3, 1.3)
            ax.set_ylim(-0.15, 2.1)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"t = {t / rig.fps:.1f} s", fontsize=8)
        axes[r, 0].set_ylabel(label, fontsize=8)
    fig.suptitle(
        "source rig (light) beside converted SMPL-24 (dark); blue = left side, red = right; same camera", fontsize=10
    )
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    return save_figure(fig, path, dpi=dpi)
