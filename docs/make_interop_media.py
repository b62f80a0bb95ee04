"""The "any rig in" example of docs/interop.md: a rig no shipped map fits, converted without a map.

    .venv/bin/python docs/make_interop_media.py [--out /tmp/interop]

Makes a Mixamo-named, Z-up rig (``mixamorig:Hips``, ``mixamorig:LeftUpLeg`` ... on SMPL's mean
skeleton, turned so Z is up, as Blender or Unreal export it), moves it with a clip of the bundled
CMU sample (the inverse retargeting, ``Retargeter.to_rig``), writes it as BVH in centimetres, then
runs ``shapecast convert`` on that file with no map: the map it infers (printed, and saved with
``--save-map``) and the contact sheet, docs/media/interop_any_rig.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MIXAMO = {
    "pelvis": "Hips",
    "left_hip": "LeftUpLeg",
    "right_hip": "RightUpLeg",
    "spine1": "Spine",
    "left_knee": "LeftLeg",
    "right_knee": "RightLeg",
    "spine2": "Spine1",
    "left_ankle": "LeftFoot",
    "right_ankle": "RightFoot",
    "spine3": "Spine2",
    "left_foot": "LeftToeBase",
    "right_foot": "RightToeBase",
    "neck": "Neck",
    "left_collar": "LeftShoulder",
    "right_collar": "RightShoulder",
    "head": "Head",
    "left_shoulder": "LeftArm",
    "right_shoulder": "RightArm",
    "left_elbow": "LeftForeArm",
    "right_elbow": "RightForeArm",
    "left_wrist": "LeftHand",
    "right_wrist": "RightHand",
    "left_hand": "LeftHandMiddle1",
    "right_hand": "RightHandMiddle1",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/interop"))
    ap.add_argument("--sequence", default="test.walking_18")
    args = ap.parse_args()

    import numpy as np

    from shapecast.cli.main import main as cli
    from shapecast.data.formats import read_any
    from shapecast.data.formats.bvh_write import smpl_rig, write_bvh
    from shapecast.geometry.skeleton import Skeleton
    from shapecast.retarget.core import Retargeter
    from shapecast.retarget.joint_map import JointMap

    motion = read_any(ROOT / "src/shapecast/sample_data/cmu_smpl.h5", sequence=args.sequence).slice(0, 100)
    smpl = smpl_rig(motion).skeleton  # SMPL-24 and its end sites
    z_up = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # Y up -> Z up
    names = tuple(
        f"mixamorig:{MIXAMO[n]}" if n in MIXAMO else f"mixamorig:{MIXAMO[n[:-4]]}_end" for n in smpl.joint_names
    )
    rig_skeleton = Skeleton("mixamo", names, smpl.parents, smpl.offsets_m @ z_up.T)
    by_role = JointMap("mixamo", {k: f"mixamorig:{v}" for k, v in MIXAMO.items()}, up="z")
    rig = Retargeter(rig_skeleton, by_role, "z").to_rig(motion)
    args.out.mkdir(parents=True, exist_ok=True)
    bvh = args.out / "mixamo_walk.bvh"
    write_bvh(bvh, rig, unit_m=0.01)
    print(f"wrote {bvh} ({rig_skeleton.num_joints} joints, Z up, cm)")
    sheet = ROOT / "docs/media/interop_any_rig.png"
    try:
        cli(
            [
                "convert",
                str(bvh),
                "-o",
                str(args.out / "walk.npz"),
                "--save-map",
                str(args.out / "mixamo_map.yaml"),
                "--contact-sheet",
                str(sheet),
                "-q",
            ]
        )
    except SystemExit as e:
        if e.code:
            raise
    print(f"wrote {sheet}")


if __name__ == "__main__":
    main()
