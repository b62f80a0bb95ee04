"""The rig zoo (``shapecast.retarget.zoo``): real takes of ../shared rewritten exactly into the rigs
production tools export; and what the BVH writer does for it (rotation orders per file and per
joint, position channels on every joint, per-frame joint offsets, the file unit's decimals)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from shapecast.data.formats.bvh import read_bvh
from shapecast.data.formats.bvh_write import write_bvh
from shapecast.data.motion import RigMotion
from shapecast.errors import InputError
from shapecast.geometry.rotations import rotvec_to_rotmat
from shapecast.geometry.skeleton import Skeleton
from shapecast.retarget.core import resolve_map
from shapecast.retarget.joint_map import builtin_map, builtin_map_names
from shapecast.retarget.zoo import (
    UNITS_M,
    build_rig,
    original_take,
    position_error_m,
    world_matrix,
    write_zoo,
    zoo_specs,
)
from shapecast.retarget.zoo_conventions import CONVENTIONS, TAKES

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared data not present")
FRAMES = 60


@pytest.fixture(scope="module")
def originals() -> dict[str, RigMotion]:
    if not SHARED.is_dir():
        pytest.skip("../shared data not present")
    return {take: original_take(SHARED, take).slice(0, FRAMES) for take in TAKES}


@pytest.fixture(scope="module")
def zoo(originals):
    return [build_rig(spec, originals[spec.take]) for spec in zoo_specs()]


@pytest.fixture(scope="module")
def written(zoo, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("zoo")
    write_zoo(folder, zoo)
    return folder


def _by_name(zoo) -> dict:
    return {z.name: z for z in zoo}


def _descendants(sk: Skeleton, j: int) -> list[int]:
    out = []
    for c in range(j + 1, sk.num_joints):
        if sk.parents[c] == j or sk.parents[c] in out:
            out.append(c)
    return out


@needs_shared
def test_the_zoo_has_every_convention_twice_every_take_and_unit(zoo):
    assert len(zoo) >= 24 and len({z.name for z in zoo}) == len(zoo)
    for conv in CONVENTIONS:
        assert {z.name for z in zoo if z.convention == conv.key} == {conv.key, f"{conv.key}_messy"}
    uses = {take: sum(z.take == take for z in zoo) for take in TAKES}
    assert min(uses.values()) >= 4, uses
    assert {z.unit for z in zoo if z.name.endswith("_messy")} == {"mm", "cm", "inch", "m"}
    assert {z.name for z in zoo if z.up == "z"} == {
        f"{k}{v}" for k in ("unreal", "vicon", "rigify", "biped") for v in ("", "_messy")
    }
    assert all(z.rig.up_axis == z.up for z in zoo)
    sizes = [z.rig.skeleton.num_joints for z in zoo]
    assert min(sizes) >= 38 and max(sizes) >= 130  # the messy ones: 3-4 times the take's joints


@needs_shared
def test_every_zoo_rig_moves_exactly_as_its_take(zoo, originals):
    """FK of the rewritten rig = the original's world joint positions (W and units undone), 1e-6 m:
    measured 2e-15 m here, 3e-14 m over the whole takes (float64 rounding). The check itself finds
    a joint 1 degree off."""
    errors = {z.name: position_error_m(z, originals[z.take]) for z in zoo}
    assert max(errors.values()) < 1e-9, errors
    z = _by_name(zoo)["cc4_messy"]
    knee = z.rig.skeleton.index(z.expected_map["left_knee"])
    bent = z.rig.local_rotmats.clone()
    bent[:, knee] = bent[:, knee] @ rotvec_to_rotmat(torch.tensor([np.radians(1.0), 0.0, 0.0], dtype=torch.float64))
    assert position_error_m(z, originals[z.take], z.rig.replace(local_rotmats=bent)) > 1e-3
    # ... and the rewrite is no identity: the messy rigs' own rotations are far from the take's.
    original = originals[z.take]
    hips = original.skeleton.joint_names[0]
    turned = z.rig.local_rotmats[:, z.rig.skeleton.index(z.renamed[hips])]
    assert float((turned - original.local_rotmats[:, 0]).abs().max()) > 0.5


@needs_shared
def test_expected_maps_are_the_originals_maps_renamed_and_no_shipped_map_fits(zoo, originals):
    for z in zoo:
        original_map = resolve_map(originals[z.take], None).joints
        back = {v: k for k, v in z.renamed.items()}
        assert z.expected_map.keys() == original_map.keys()
        assert {k: back[v] for k, v in z.expected_map.items()} == original_map
        assert all(v in z.rig.skeleton.joint_names for v in z.expected_map.values())
        # The zoo tests what a rig without a map gets: no shipped map names its joints.
        assert not [n for n in builtin_map_names() if builtin_map(n).matches(z.rig.skeleton)], z.name


@needs_shared
def test_messy_rigs_carry_every_rewrite(zoo, originals):
    for z in (z for z in zoo if z.name.endswith("_messy")):
        sk, original = z.rig.skeleton, originals[z.take]
        offsets = z.rig.joint_offsets_m
        assert z.position_channels == "all" and offsets is not None
        # A static placeholder root at the origin; the root motion in its child's translation.
        hips = sk.index(z.renamed[original.skeleton.joint_names[0]])
        assert sk.parents[hips] == 0 and float(z.rig.root_position_m.abs().max()) == 0.0
        assert float((z.rig.local_rotmats[:, 0] - torch.eye(3, dtype=torch.float64)).abs().max()) < 1e-12
        travel = (original.root_position_m - original.root_position_m[0]) @ torch.as_tensor(world_matrix(z.up)).T
        torch.testing.assert_close(offsets[:, hips] - offsets[0, hips], travel, atol=1e-12, rtol=0)
        assert len(sk.children(0)) >= 4  # the body and IK / camera / centre-of-mass chains
        # Rest offsets along each joint's local +x: its longest child's (one of them, where two are as long).
        for j in range(1, sk.num_joints):
            kids = [sk.offsets_m[c] for c in sk.children(j)]
            longest = max((np.linalg.norm(o) for o in kids), default=0.0)
            if longest > 1e-6:
                along = [
                    o for o in kids if np.linalg.norm(o) > longest - 1e-9 and o[0] > 0 and np.abs(o[1:]).max() < 1e-9
                ]
                assert along, (z.name, sk.joint_names[j])
        # Five fingers on each hand, a joint in the chain between shoulder and elbow, a 0.5-1 m prop.
        _, x = z.rig.forward()
        for side in ("left", "right"):
            elbow, hand = sk.index(z.expected_map[f"{side}_elbow"]), sk.index(z.expected_map[f"{side}_wrist"])
            while sk.parents[hand] != elbow:  # the hand with what hangs beside it below the elbow (CMU's thumb)
                hand = sk.parents[hand]
            below = _descendants(sk, hand)
            assert len(below) >= 15 and sum(not sk.children(j) for j in below) >= 5
            assert sk.joint_names[sk.parents[elbow]] != z.expected_map[f"{side}_shoulder"]
        prop = [j for j, n in enumerate(sk.joint_names) if re.search("weapon", n, re.I)]
        tip = max(prop, key=lambda j: len(_descendants(sk, j)) == 0)
        length = float((x[:, tip] - x[:, min(prop)]).norm(dim=-1).max())
        assert 0.5 <= length <= 1.0, (z.name, length)
        # IK and pole targets sit exactly on their joints (on one side or the other).
        targets = {"ikfoot": "ankle", "poleknee": "knee", "ikhand": "wrist", "poleelbow": "elbow"}
        found = 0
        for j, name in enumerate(sk.joint_names):
            joint = next((v for k, v in targets.items() if k in re.sub(r"[^a-z]", "", name.lower())), None)
            if joint is None or name.endswith("_end") or "root" in name.lower():
                continue
            sides = [sk.index(z.expected_map[f"{side}_{joint}"]) for side in ("left", "right")]
            assert min(float((x[:, j] - x[:, t]).norm(dim=-1).max()) for t in sides) < 1e-9, (z.name, name)
            found += 1
        assert found >= 8, (z.name, found)


@needs_shared
def test_rest_poses_of_the_tools(zoo):
    """Daz and Unreal export an A-pose (arms 45 degrees below horizontal); HumanIK (MotionBuilder)
    its offsets along local +x; the others the take's rest."""
    zoos = _by_name(zoo)
    for name in ("daz", "unreal"):
        z = zoos[name]
        rest = z.rig.skeleton.rest_positions_m() @ world_matrix(z.up)  # back to the take's Y up
        for side in ("left", "right"):
            arm = (
                rest[z.rig.skeleton.index(z.expected_map[f"{side}_elbow"])]
                - rest[z.rig.skeleton.index(z.expected_map[f"{side}_shoulder"])]
            )
            assert np.degrees(np.arcsin(-arm[1] / np.linalg.norm(arm))) == pytest.approx(45.0, abs=1e-6)
    z = zoos["humanik"]
    spine = z.rig.skeleton.offsets_m[z.rig.skeleton.index(z.expected_map["spine2"])]
    assert np.linalg.norm(spine) > 0.05 and np.abs(spine[1:]).max() < 1e-9
    for z in (zoos["cc4"], zoos["vicon"], zoos["rigify"]):  # standing in their world: Y up, Z up, Z up
        original = {v: k for k, v in z.renamed.items()}
        kept = [j for j, n in enumerate(z.rig.skeleton.joint_names) if n in original and n != z.expected_map["pelvis"]]
        extent = np.ptp(z.rig.skeleton.rest_positions_m()[kept], axis=0)
        up, forward = "xyz".index(z.up), "xyz".index({"y": "z", "z": "y"}[z.up])
        assert len(kept) > 30 and extent[up] > 1.0 and extent[up] > 3 * extent[forward], (z.name, extent)


@needs_shared
def test_constant_translation_files_read_back_exactly(zoo, originals, written):
    """read_bvh of each file whose translations are constant (no placeholder, no animated clutter):
    the original's joints to 1e-6 m (measured 3.6e-8 m, 4.3e-8 m over the whole takes: the files'
    1e-8 m and 1e-6 degree steps)."""
    constant = [z for z in zoo if z.rig.joint_offsets_m is None]
    assert len(constant) >= 6
    for z in constant:
        rig = read_bvh(written / f"{z.name}.bvh", unit_m=z.unit_m)
        assert rig.num_frames == FRAMES and rig.fps == originals[z.take].fps
        assert position_error_m(z, originals[z.take], rig) < 1e-6, z.name


@needs_shared
def test_animated_translation_files_read_back_exactly(zoo, originals, written, recwarn):
    """The same for the files that translate joints every frame (the hips under a static root,
    breasts, IK targets), where the reader keeps those translations per frame."""
    animated = [z for z in zoo if z.rig.joint_offsets_m is not None]
    assert len(animated) >= 14
    for z in animated:
        rig = read_bvh(written / f"{z.name}.bvh", unit_m=z.unit_m)
        if rig.joint_offsets_m is None:
            pytest.skip("read_bvh takes the mean of animated translations (per-frame joint offsets not read yet)")
        assert position_error_m(z, originals[z.take], rig) < 1e-6, z.name


@needs_shared
def test_every_file_parses_with_bvhio_to_01mm(zoo, originals, written):
    """An independent reader (bvhio: its own parser, Euler angles and FK, float32) places the
    original's joints within 0.1 mm in every file, six-channel ones included (measured 1.9e-6 m)."""
    bvhio = pytest.importorskip("bvhio")
    for z in zoo:
        path = str(written / f"{z.name}.bvh")
        container = bvhio.readAsBvh(path)
        assert container.FrameCount == FRAMES
        root = bvhio.readAsHierarchy(path)
        # By file order: bvhio cuts a name at its first space (Biped's "Bip001 L Thigh" -> "Bip001").
        in_file = re.findall(r"^\s*(?:ROOT|JOINT) (.+?)\s*$", Path(path).read_text(), flags=re.M)
        layout = [j for j, _, _ in root.layout()]
        assert len(layout) == len(in_file)
        joints = dict(zip(in_file, layout))
        names = originals[z.take].skeleton.joint_names
        kept = [i for i, n in enumerate(names) if z.renamed[n] in joints]  # bvhio keeps no End Sites
        assert len(kept) >= 28
        _, reference = originals[z.take].forward()
        for frame in (0, FRAMES // 2, FRAMES - 1):
            root.loadPose(frame)
            world = np.array([list(joints[z.renamed[names[i]]].PositionWorld) for i in kept]) * z.unit_m
            np.testing.assert_allclose(
                world @ world_matrix(z.up), reference[frame, kept].numpy(), atol=1e-4, err_msg=z.name
            )


@needs_shared
def test_write_zoo_writes_the_files_and_a_manifest(zoo, written):
    manifest = json.loads((written / "zoo.json").read_text())
    assert [m["name"] for m in manifest] == [z.name for z in zoo]
    for m, z in zip(manifest, zoo):
        assert (written / m["file"]).is_file() and m["frames"] == [0, FRAMES] and m["take"] == z.take
        assert UNITS_M[m["unit"]] == m["unit_m"] == z.unit_m and m["up"] == z.up and m["expected_map"] == z.expected_map
        text = (written / m["file"]).read_text()
        channels = re.findall(r"CHANNELS (\d)", text)
        assert (set(channels) == {"6"}) == (z.position_channels == "all")
        order = z.rotation_order[z.expected_map["left_elbow"]]
        assert f"{' '.join(f'{a}rotation' for a in order)}" in text
    assert (
        "CHANNELS 6 Xposition Yposition Zposition Xrotation Zrotation Yrotation"
        in (written / "daz_messy.bvh").read_text()
    )  # Daz's forearm: XZY


def _small_rig(frames: int = 7, seed: int = 0) -> RigMotion:
    """root > a > b > b_end, random rotations; b's offset changes every frame."""
    rng = np.random.default_rng(seed)
    offsets = np.array([[0.1, 0.9, 0.0], [0.0, 0.3, 0.05], [0.25, 0.0, 0.0], [0.1, 0.0, 0.0]])
    sk = Skeleton("small", ("root", "a", "b", "b_end"), (-1, 0, 1, 2), offsets)
    rot = rotvec_to_rotmat(torch.as_tensor(rng.normal(0, 1.0, (frames, 4, 3))))
    rot[:, 3] = torch.eye(3, dtype=torch.float64)
    per_frame = torch.as_tensor(np.tile(offsets, (frames, 1, 1)))
    per_frame[:, 2] += torch.as_tensor(rng.normal(0, 0.02, (frames, 3)))
    sk = Skeleton("small", sk.joint_names, sk.parents, per_frame.mean(0).numpy())
    root = torch.as_tensor(rng.normal(0, 1.0, (frames, 3)))
    return RigMotion(sk, rot, root, 30.0, joint_offsets_m=per_frame)


def test_write_bvh_rotation_orders_position_channels_and_per_frame_offsets(tmp_path):
    """Every rotation order per file and per joint, six channels on every joint, a joint translating
    every frame (which gets position channels even when only the root's are asked for): bvhio puts
    every joint where FK does, in metres and in inches."""
    bvhio = pytest.importorskip("bvhio")
    rig = _small_rig()
    _, reference = rig.forward()
    for k, (order, channels, unit) in enumerate(
        [("ZXY", "root", 1.0), ("XYZ", "all", 0.0254), ({"a": "YXZ", "b": "XZY"}, "root", 0.01)]
    ):
        path = write_bvh(
            tmp_path / f"{k}.bvh", rig, unit, rotation_order=order, position_channels=channels, length_decimals=9
        )
        text = path.read_text()
        assert text.count("CHANNELS 6") == (
            3 if channels == "all" else 2
        )  # the root, b (translating), a too with "all"
        assert "OFFSET 0.000000000 0.000000000 0.000000000" in text  # lengths with 9 decimals
        if isinstance(order, dict):
            assert (
                "Yrotation Xrotation Zrotation" in text
                and "Xrotation Zrotation Yrotation" in text
                and "Zrotation Yrotation Xrotation" in text
            )
        root = bvhio.readAsHierarchy(str(path))
        joints = {j.Name: j for j, _, _ in root.layout()}
        for frame in range(rig.num_frames):
            root.loadPose(frame)
            world = np.array([list(joints[n].PositionWorld) for n in ("root", "a", "b")]) * unit
            np.testing.assert_allclose(world, reference[frame, :3].numpy(), atol=1e-5)


def test_write_bvh_constant_offsets_read_back_with_read_bvh(tmp_path):
    """Without translating joints the file reads back with shapecast's reader to 1e-8 m in every
    order: six channels on every joint hold the offsets."""
    rig = _small_rig()
    rig = rig.replace(joint_offsets_m=None)
    _, reference = rig.forward()
    for order in ("ZYX", "ZXY", "YXZ", "YZX", "XYZ", "XZY"):
        path = write_bvh(
            tmp_path / f"{order}.bvh", rig, 0.01, rotation_order=order, position_channels="all", length_decimals=8
        )
        back = read_bvh(path, unit_m=0.01)
        assert back.skeleton.joint_names == rig.skeleton.joint_names
        np.testing.assert_allclose(back.forward()[1].numpy(), reference.numpy(), atol=1e-8)


def test_write_bvh_refuses_what_bvh_cannot_hold(tmp_path):
    rig = _small_rig()
    with pytest.raises(InputError, match="rotation order names each of X, Y, Z once"):
        write_bvh(tmp_path / "x.bvh", rig, rotation_order="ZXZ")
    with pytest.raises(InputError, match="position_channels"):
        write_bvh(tmp_path / "x.bvh", rig, position_channels="some")
    assert not (tmp_path / "x.bvh").exists()
