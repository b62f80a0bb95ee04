"""Check that ``shapecast export`` BVH opens in Blender's importer the right way up and facing front.

Two steps, two Pythons (Blender's ``bpy`` module is not a project dependency; it installs into a
scratch venv: ``python3.11 -m venv /tmp/bpyvenv && /tmp/bpyvenv/bin/pip install bpy``):

    .venv/bin/python docs/check_bvh_blender.py export /tmp/bvhcheck      # BVH + expected joints
    /tmp/bpyvenv/bin/python docs/check_bvh_blender.py blender /tmp/bvhcheck  # import, compare, report
    .venv/bin/python docs/check_bvh_blender.py plot /tmp/bvhcheck        # docs/media/interop_bvh_blender.png

The first writes a real clip of the bundled CMU sample (on a random body shape) and the SMPL rest
pose standing at the origin as BVH, with the joints shapecast computes for them turned into
Blender's axes as its importer's defaults (forward -Z, up Y) turn the file: (x, y, z) -> (x, -z, y).
The second imports each file with the importer's defaults, reads every bone's head in world space
at every frame, and prints a JSON report: the largest distance to the expected joints, whether the
head is above the feet (+Z), whether the toes point to -Y (Blender's front view looks at the body's
front), whether the left hip is on +X, and the frame rate the importer set. The third draws the
bones as Blender placed them, in its front and right views (bones do not show in Blender's own
renders).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def export(folder: Path) -> None:
    import numpy as np

    from shapecast.body.smpl import SMPL_JOINT_NAMES, smpl_joints_m
    from shapecast.data.formats.bvh_write import export_bvh
    from shapecast.data.motion import Motion
    from shapecast.data.store import Store
    from shapecast.sample_data import CMU_SMPL

    folder.mkdir(parents=True, exist_ok=True)
    with Store(CMU_SMPL) as s:
        clip = s.motion(s.split("test")[0]).slice(0, 100)
    clip = clip.replace(betas=np.random.default_rng(0).normal(0, 1, 10).astype(np.float32))
    rest = Motion(poses=np.zeros((2, 24, 3), np.float32), trans=np.zeros((2, 3), np.float32), fps=25.0)
    for name, motion in (("clip", clip), ("rest", rest)):
        export_bvh(motion, folder / f"{name}.bvh")
        joints = smpl_joints_m(motion.poses, motion.betas, motion.trans).numpy()
        np.save(folder / f"{name}_blender_m.npy", joints[..., [0, 2, 1]] * (1, -1, 1))
    (folder / "joints.json").write_text(json.dumps(list(SMPL_JOINT_NAMES)))
    print(f"wrote {folder}/clip.bvh, rest.bvh and the expected joints")


def blender(folder: Path) -> None:
    import bpy
    import numpy as np

    names = json.loads((folder / "joints.json").read_text())
    report = {"blender": bpy.app.version_string}
    for name in ("rest", "clip"):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_anim.bvh(filepath=str(folder / f"{name}.bvh"), update_scene_fps=True)  # otherwise the defaults
        arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
        expected = np.load(folder / f"{name}_blender_m.npy")
        scene = bpy.context.scene
        got = np.zeros_like(expected)
        for f in range(expected.shape[0]):
            scene.frame_set(scene.frame_start + f)
            for j, n in enumerate(names):
                got[f, j] = np.asarray(arm.matrix_world @ arm.pose.bones[n].head)
        np.save(folder / f"{name}_from_blender_m.npy", got)
        j = {n: i for i, n in enumerate(names)}
        first = got[0]
        report[name] = {
            "frames": int(expected.shape[0]),
            "fps": scene.render.fps / scene.render.fps_base,
            "max_joint_error_mm": float(np.abs(got - expected).max() * 1000),
            "head_above_feet_m": float(first[j["head"], 2] - first[[j["left_ankle"], j["right_ankle"]], 2].mean()),
            "toes_ahead_of_ankles_along_minus_y_m": float(
                (first[[j["left_ankle"], j["right_ankle"]], 1] - first[[j["left_foot"], j["right_foot"]], 1]).mean()
            ),
            "left_hip_minus_right_hip_x_m": float(first[j["left_hip"], 0] - first[j["right_hip"], 0]),
        }
    print(json.dumps(report, indent=1))


def plot(folder: Path, out: Path = Path(__file__).parent / "media" / "interop_bvh_blender.png") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from shapecast.body.smpl import SMPL_PARENTS
    from shapecast.fileio import atomic_path

    got = np.load(folder / "clip_from_blender_m.npy")
    frames = (0, 30, 60, 90)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.3))
    for ax, (h, label) in zip(
        axes, ((0, "front view (numpad 1): X right, Z up"), (1, "right view (numpad 3): Y right, Z up"))
    ):
        for k, f in enumerate(frames):
            p = got[f]
            shift = np.zeros(3)
            shift[h] = 0.0 if h else 0.9 * k - p[0, 0]  # the front view spreads the frames sideways
            for c, par in enumerate(SMPL_PARENTS):
                if par >= 0:
                    colour = (
                        "tab:blue"
                        if c in (1, 4, 7, 10, 13, 16, 18, 20, 22)
                        else "tab:red"
                        if c in (2, 5, 8, 11, 14, 17, 19, 21, 23)
                        else "0.3"
                    )
                    ax.plot(*(np.stack([p[par], p[c]]) + shift)[:, [h, 2]].T, color=colour, lw=2)
        ax.set_title(f"Blender, {label}", fontsize=9)
        ax.set_aspect("equal")
        ax.axhline(0, color="0.8", lw=1)
    fig.suptitle(
        "shapecast export clip.bvh -> Blender's BVH importer (defaults); blue: the body's left, red: its right",
        fontsize=10,
    )
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=90)
    print(f"wrote {out}")


if __name__ == "__main__":
    {"export": export, "blender": blender, "plot": plot}[sys.argv[1]](Path(sys.argv[2]))
