"""BVH and ASF/AMC readers against independent FK written here with scipy's Euler conventions."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from shapecast.data.formats.asfamc import find_asf, read_asf_amc
from shapecast.data.formats.bvh import guess_length_unit_m, read_bvh
from shapecast.data.formats.rig import euler_rotmats_deg
from shapecast.errors import InputError

RNG = np.random.default_rng(0)


def test_euler_rotmats_match_scipy_intrinsic():
    angles = RNG.uniform(-170, 170, size=(5, 3))
    for order in ("ZYX", "XYZ", "YXZ", "ZXY"):
        ours = euler_rotmats_deg(order, torch.as_tensor(angles)).numpy()
        ref = Rotation.from_euler(order, angles, degrees=True).as_matrix()  # uppercase = intrinsic
        assert np.allclose(ours, ref, atol=1e-12)


# --- BVH -----------------------------------------------------------------------------------------

ORDERS = {"Hips": "ZXY", "Chest": "YXZ", "Arm": "XYZ"}


def _bvh_text(frames: np.ndarray, newline: str = "\n", frame_time: str = "0.0333333") -> str:
    h = [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "  OFFSET 0.0 90.0 0.0",
        "  CHANNELS 6 Xposition Yposition Zposition " + " ".join(f"{a}rotation" for a in ORDERS["Hips"]),
        "  JOINT Chest",
        "  {",
        "    OFFSET 0 20 1",
        "    CHANNELS 3 " + " ".join(f"{a}rotation" for a in ORDERS["Chest"]),
        "    JOINT Arm",
        "    {",
        "      OFFSET 15 5 0",
        "      CHANNELS 3 " + " ".join(f"{a}rotation" for a in ORDERS["Arm"]),
        "      End Site",
        "      {",
        "        OFFSET 25 0 0",
        "      }",
        "    }",
        "  }",
        "  JOINT Leg",
        "  {",
        "    OFFSET -10 -85 0",
        "    CHANNELS 1 Xrotation",
        "    End Site",
        "    {",
        "      OFFSET 0 -5 8",
        "    }",
        "  }",
        "}",
        "MOTION",
        f"Frames: {len(frames)}",
        f"Frame Time: {frame_time}",
    ]
    h += [" ".join(f"{v:.6f}" for v in row) for row in frames]
    return newline.join(h) + newline


def _bvh_frames(t: int) -> np.ndarray:
    pos = RNG.normal(size=(t, 3)) * 30
    rot = RNG.uniform(-120, 120, size=(t, 10))
    return np.concatenate([pos, rot], axis=1)


def _bvh_reference_positions_cm(frames: np.ndarray) -> dict[str, np.ndarray]:
    """FK of the fixture with scipy: R = from_euler(listed order, intrinsic)."""
    out = {}
    for f in frames:
        r_hips = Rotation.from_euler(ORDERS["Hips"], f[3:6], degrees=True)
        r_chest = r_hips * Rotation.from_euler(ORDERS["Chest"], f[6:9], degrees=True)
        r_arm = r_chest * Rotation.from_euler(ORDERS["Arm"], f[9:12], degrees=True)
        r_leg = r_hips * Rotation.from_euler("X", f[12:13], degrees=True)
        hips = f[:3] + [0, 90, 0]
        chest = hips + r_hips.apply([0, 20, 1])
        arm = chest + r_chest.apply([15, 5, 0])
        pts = {
            "Hips": hips,
            "Chest": chest,
            "Arm": arm,
            "Arm_end": arm + r_arm.apply([25, 0, 0]),
            "Leg": hips + r_hips.apply([-10, -85, 0]),
        }
        pts["Leg_end"] = pts["Leg"] + r_leg.apply([0, -5, 8])
        for k, v in pts.items():
            out.setdefault(k, []).append(v)
    return {k: np.stack(v) for k, v in out.items()}


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_bvh_channel_orders_offsets_end_sites(tmp_path, newline):
    frames = _bvh_frames(7)
    path = tmp_path / "fixture.bvh"
    path.write_bytes(_bvh_text(frames, newline).encode())
    rig = read_bvh(path, unit_m=0.01)
    assert rig.skeleton.joint_names == ("Hips", "Chest", "Arm", "Arm_end", "Leg", "Leg_end")
    assert rig.fps == 30.0 and rig.num_frames == 7
    _, pos = rig.forward()
    ref = _bvh_reference_positions_cm(frames)
    for name, expected in ref.items():
        assert np.allclose(pos[:, rig.skeleton.index(name)].numpy(), expected * 0.01, atol=1e-6), name


def test_bvh_joint_names_of_several_words_and_keyword_names(tmp_path):
    """3ds Max Biped writes "JOINT Bip001 L Thigh"; Unreal's root joint is "root": the same file with
    such names reads to the same motion under those names."""
    frames = _bvh_frames(5)
    plain = tmp_path / "plain.bvh"
    plain.write_text(_bvh_text(frames))
    spaced = tmp_path / "spaced.bvh"
    names = {"Hips": "root", "Chest": "Bip001  Spine3", "Arm": "Bip001 L UpperArm", "Leg": "Bip001 L Thigh"}
    text = _bvh_text(frames)
    for old, new in names.items():
        text = text.replace(f"ROOT {old}\n", f"ROOT {new}\n").replace(f"JOINT {old}\n", f"JOINT {new}\n")
    spaced.write_text(text)
    a, b = read_bvh(plain, unit_m=0.01), read_bvh(spaced, unit_m=0.01)
    assert b.skeleton.joint_names == (
        "root",
        "Bip001 Spine3",
        "Bip001 L UpperArm",
        "Bip001 L UpperArm_end",
        "Bip001 L Thigh",
        "Bip001 L Thigh_end",
    )
    assert torch.equal(a.forward()[1], b.forward()[1])
    spaced.write_text(text.replace("JOINT Bip001 L Thigh\n  {", "JOINT Bip001 L Thigh\n"))
    with pytest.raises(InputError, match="Bip001 L Thigh: expected '{', found 'OFFSET'"):
        read_bvh(spaced, unit_m=0.01)


def test_bvh_unit_guess_and_frame_time(tmp_path):
    path = tmp_path / "cm.bvh"
    # The unit is guessed from the animated body's extent: a standing take (rotations zero), so the
    # guess does not hang on the module RNG's draws (random turns of this five-joint fixture can
    # fold it below 100 units, where inches fit first).
    frames = _bvh_frames(2)
    frames[:, 3:] = 0
    path.write_text(_bvh_text(frames, frame_time="0.0083333"))
    rig = read_bvh(path)
    # height: 20 + 5 (arm) + 85 + 5 (leg) = 115 cm -> centimetres
    assert rig.meta["file_unit_m"] == 0.01 and rig.meta["unit_guessed"]
    assert rig.fps == 120.0
    assert guess_length_unit_m(1.7) == 1.0 and guess_length_unit_m(1700) == 0.001
    assert guess_length_unit_m(30.0) == pytest.approx(0.0254 / 0.45)
    assert guess_length_unit_m(5.0) is None


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda t: t.rsplit("\n", 3)[0] + "\n", "truncated"),
        (lambda t: t.replace("HIERARCHY", "HIERARCHIE"), "not a BVH"),
        (lambda t: t.replace("Xrotation\n", "Wrotation\n", 1), "rotation"),
        (lambda t: t.replace("MOTION", ""), "hierarchy"),
        (lambda t: t.replace("Frame Time: 0.0333333", "Frame Time: 0"), "Frame Time"),
        (lambda t: t.rsplit("\n", 2)[0] + "\nnan " * 13 + "\n", "NaN"),
        (lambda t: t.rsplit("\n", 2)[0] + "\n1 2 x 4\n", "not a number"),
    ],
)
def test_bvh_bad_input_raises_input_error(tmp_path, mutate, message):
    path = tmp_path / "bad.bvh"
    path.write_text(mutate(_bvh_text(_bvh_frames(3))))
    with pytest.raises(InputError, match=message) as err:
        read_bvh(path, unit_m=0.01)
    assert err.value.path == str(path)


# --- ASF / AMC -------------------------------------------------------------------------------------

ASF_BONES = {  # name: (parent, direction, length, axis angles xyz (deg), axis order, dofs)
    "spine": ("root", (0, 1, 0), 10.0, (0, 0, 0), "XYZ", ("rx", "ry", "rz")),
    "arm": ("spine", (1, 0, 0), 6.0, (10, -20, 30), "ZYX", ("rz", "rx")),
    "hand": ("arm", (1, 0.5, 0), 2.0, (0, 0, 45), "XYZ", ("ry",)),
    "leg": ("root", (0, -1, 0), 12.0, (-90, 0, 20), "XYZ", ("rx", "rz")),
}


def _asf_text(angle: str) -> str:
    conv = (lambda d: d) if angle == "deg" else np.radians
    lines = [
        ":version 1.10",
        ":name fixture",
        ":units",
        "  mass 1.0",
        "  length 0.5",
        f"  angle {angle}",
        ":documentation",
        "  test",
        ":root",
        "   order TX TY TZ RZ RX RY",
        "   axis XYZ",
        "   position 0 0 0",
        "   orientation 0 0 0",
        ":bonedata",
    ]
    for i, (name, (_, d, length, axis, order, dofs)) in enumerate(ASF_BONES.items()):
        a = conv(np.asarray(axis, float))
        lines += [
            "  begin",
            f"     id {i + 1}",
            f"     name {name}",
            f"     direction {d[0]} {d[1]} {d[2]}",
            f"     length {length}",
            f"     axis {a[0]} {a[1]} {a[2]} {order}",
            f"    dof {' '.join(dofs)}",
            "    limits (-180.0, 180.0)",
            "  end",
        ]
    lines += [":hierarchy", "  begin", "    root spine leg", "    spine arm", "    arm hand", "  end"]
    return "\r\n".join(lines) + "\r\n"


def _amc_values(t: int) -> list[dict[str, np.ndarray]]:
    frames = []
    for _ in range(t):
        f = {"root": np.concatenate([RNG.normal(size=3) * 5, RNG.uniform(-90, 90, 3)])}
        for name, (*_, dofs) in ASF_BONES.items():
            f[name] = RNG.uniform(-80, 80, len(dofs))
        frames.append(f)
    return frames


def _amc_text(frames, angle: str) -> str:
    conv = (lambda d: d) if angle == "deg" else np.radians
    lines = ["# fixture", ":FULLY-SPECIFIED", ":DEGREES" if angle == "deg" else ":RADIANS"]
    for i, f in enumerate(frames):
        lines.append(str(i + 1))
        lines.append("root " + " ".join(f"{v:.9f}" for v in np.concatenate([f["root"][:3], conv(f["root"][3:])])))
        lines += [f"{name} " + " ".join(f"{v:.9f}" for v in conv(vals)) for name, vals in f.items() if name != "root"]
    return "\r\n".join(lines) + "\r\n"


def _asf_reference_positions(frames) -> dict[str, np.ndarray]:
    """Acclaim FK with scipy: fixed-axis (extrinsic, lowercase) rotations in the written order,
    W = W_parent C M C^-1, bone end = start + W direction * length; units 1/0.5 inch."""
    unit = 0.0254 / 0.5
    out = {}
    for f in frames:
        w = {"root": Rotation.from_euler("zxy", f["root"][3:], degrees=True)}
        start = {"root": f["root"][:3] * unit}
        end = {"root": start["root"]}
        for name, (parent, d, length, axis, order, dofs) in ASF_BONES.items():
            c = Rotation.from_euler(order.lower(), [axis["XYZ".index(a)] for a in order], degrees=True)
            m = Rotation.from_euler("".join(x[1] for x in dofs), f[name], degrees=True)
            w[name] = w[parent] * c * m * c.inv()
            start[name] = end[parent]
            end[name] = start[name] + w[name].apply(np.asarray(d) / np.linalg.norm(d) * length * unit)
        for name in ASF_BONES:
            out.setdefault(name, []).append(start[name])
        out.setdefault("hand_end", []).append(end["hand"])
        out.setdefault("leg_end", []).append(end["leg"])
    return {k: np.stack(v) for k, v in out.items()}


@pytest.mark.parametrize("angle", ["deg", "rad"])
def test_asf_amc_degrees_axis_and_order_fields(tmp_path, angle):
    frames = _amc_values(5)
    (tmp_path / "07.asf").write_bytes(_asf_text(angle).encode())
    (tmp_path / "07_03.amc").write_bytes(_amc_text(frames, angle).encode())
    assert find_asf(tmp_path / "07_03.amc") == tmp_path / "07.asf"
    rig = read_asf_amc(tmp_path / "07.asf", tmp_path / "07_03.amc", fps=60.0)
    assert rig.fps == 60.0 and rig.num_frames == 5
    assert rig.meta["file_unit_m"] == pytest.approx(0.0254 / 0.5)
    _, pos = rig.forward()
    for name, expected in _asf_reference_positions(frames).items():
        assert np.allclose(pos[:, rig.skeleton.index(name)].numpy(), expected, atol=1e-7), name


def test_amc_errors(tmp_path):
    (tmp_path / "07.asf").write_text(_asf_text("deg"))
    frames = _amc_values(2)
    text = _amc_text(frames, "deg")
    (tmp_path / "bad_bone.amc").write_text(text.replace("hand ", "elbow ", 1))
    with pytest.raises(InputError, match="elbow"):
        read_asf_amc(tmp_path / "07.asf", tmp_path / "bad_bone.amc")
    (tmp_path / "short.amc").write_text(text.replace("leg ", "leg 1.0\nxx ", 1).split("xx")[0])
    with pytest.raises(InputError, match="leg"):
        read_asf_amc(tmp_path / "07.asf", tmp_path / "short.amc")
    (tmp_path / "truncated.amc").write_text(text.rsplit("hand", 1)[0])
    with pytest.raises(InputError, match="frame 2 lacks hand"):
        read_asf_amc(tmp_path / "07.asf", tmp_path / "truncated.amc")
    (tmp_path / "not.asf").write_text("hello\n")
    with pytest.raises(InputError, match="bonedata"):
        read_asf_amc(tmp_path / "not.asf", tmp_path / "short.amc")
