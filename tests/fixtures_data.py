"""Small synthetic fixtures of every format shapecast.data reads (documented layouts, random content)."""

from __future__ import annotations

import pickle
from pathlib import Path

import h5py
import numpy as np

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def uv_sphere(rings: int = 82, segments: int = 84) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere: rings * segments + 2 vertices (6890 for SMPL's count), 2 * rings * segments faces."""
    verts = [[0.0, 1.0, 0.0]]
    for r in range(1, rings + 1):
        phi = np.pi * r / (rings + 1)
        for s in range(segments):
            th = 2 * np.pi * s / segments
            verts.append([np.sin(phi) * np.cos(th), np.cos(phi), np.sin(phi) * np.sin(th)])
    verts.append([0.0, -1.0, 0.0])
    v = np.asarray(verts)
    faces = []
    for s in range(segments):
        faces.append([0, 1 + (s + 1) % segments, 1 + s])
    for r in range(rings - 1):
        a, b = 1 + r * segments, 1 + (r + 1) * segments
        for s in range(segments):
            s1 = (s + 1) % segments
            faces += [[a + s, a + s1, b + s], [a + s1, b + s1, b + s]]
    last = len(v) - 1
    base = 1 + (rings - 1) * segments
    for s in range(segments):
        faces.append([last, base + s, base + (s + 1) % segments])
    return v, np.asarray(faces, np.int64)


def synthetic_smpl_model(seed: int = 0) -> dict[str, np.ndarray]:
    """A valid SMPL-format model (random shape space and regressor on a body-sized sphere)."""
    rng = np.random.default_rng(seed)
    v, f = uv_sphere()
    v = v * np.array([0.3, 0.9, 0.2])
    n = len(v)
    regressor = np.zeros((24, n))
    for j in range(24):
        idx = rng.choice(n, 8, replace=False)
        w = rng.random(8)
        regressor[j, idx] = w / w.sum()
    weights = rng.random((n, 24)) ** 4
    weights /= weights.sum(1, keepdims=True)
    parents = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
    kintree = np.array([[4294967295] + parents[1:], list(range(24))], np.int64)
    return {
        "v_template": v,
        "shapedirs": rng.normal(0, 0.01, (n, 3, 10)),
        "posedirs": rng.normal(0, 0.001, (n, 3, 207)),
        "J_regressor": regressor,
        "weights": weights,
        "kintree_table": kintree,
        "f": f,
    }


def write_smpl_pkl(path: Path, model: dict) -> Path:
    with open(path, "wb") as fh:
        pickle.dump(model, fh)
    return path


def write_amass_npz(
    path: Path,
    frames: int = 240,
    width: int = 156,
    fps: float = 120.0,
    seed: int = 0,
    frame_rate_key="mocap_framerate",
    gender=b"female",
    betas: int = 16,
) -> dict:
    rng = np.random.default_rng(seed)
    data = {
        "poses": rng.normal(0, 0.3, (frames, width)),
        "trans": np.cumsum(rng.normal(0, 0.01, (frames, 3)), 0),
        "betas": rng.normal(0, 1, betas),
        frame_rate_key: np.array(fps),
        "gender": np.array(gender),
    }
    if width > 72:
        data["dmpls"] = np.zeros((frames, 8))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **data)
    return data


def write_text_table(path: Path, frames: int, width: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    data = rng.normal(0, 0.5, (frames, width))
    data[:, :3] = rng.normal(0, 100, 3) + np.cumsum(rng.normal(0, 1, (frames, 3)), 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, data, delimiter=",", fmt="%.8f")
    return np.loadtxt(path, delimiter=",")


def write_thesis_h5(path: Path, frames: int = 30, keys=range(206), seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        for k in keys:
            g = f.create_group(f"{k:03d}")
            g["pose"] = rng.normal(0, 0.2, (4, frames, 1, 72)).astype(np.float32)
            g["betas"] = (rng.normal(0, 0.5, (4, 1, 1, 10)) + rng.normal(0, 0.01, (4, frames, 1, 10))).astype(
                np.float32
            )
