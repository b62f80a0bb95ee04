"""A small synthetic packed store (architecture.md schema 1) for the model and training tests:
smooth periodic smpl72 motion, one frequency band per action, train and test splits."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np


def synthetic_features(frames: int, action: int, seed: int, dim: int = 72) -> np.ndarray:
    """(frames, dim) float32: per column a sinusoid whose frequency depends on the action."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / 25.0
    freq = (0.5 + action) * (0.8 + 0.4 * rng.random(dim))
    phase = rng.random(dim) * 2 * np.pi
    amp = 0.1 + 0.3 * rng.random(dim)
    feats = amp * np.sin(2 * np.pi * freq * t + phase) + 0.2 * rng.standard_normal(dim)
    feats[:, -3:] = 0.05  # a constant column group, as real stores have
    return feats.astype(np.float32)


def write_synthetic_store(
    path: Path, actions=("walking", "jumping"), per_split: dict | None = None, frames: int = 160, dim: int = 72
) -> Path:
    per_split = per_split or {"train": 3, "test": 1}
    with h5py.File(path, "w") as f:
        f.attrs.update(format="shapecast-store", version=1, kind="amass", representation="smpl72", skeleton="smpl24",
                       fps=25.0, feature_dim=dim, stats_over="train", acknowledgement="", created_by="tests")
        names = {split: [] for split in per_split}
        train = []
        seed = 0
        for split, count in per_split.items():
            for a, action in enumerate(actions):
                for i in range(count):
                    name = f"{split}_{action}_{i}"
                    feats = synthetic_features(frames, a, seed, dim)
                    seed += 1
                    g = f.create_group(f"sequences/{name}")
                    g["features"] = feats
                    g["trans"] = np.zeros((frames, 3), np.float32)
                    g["betas"] = np.zeros(10, np.float32)
                    g.attrs.update(subject=f"s{i}", action=action, subaction=str(i), gender="neutral", source="synthetic", fps=25.0)
                    names[split].append(name)
                    if split == "train":
                        train.append(feats)
        for split, ns in names.items():
            f[f"splits/{split}"] = np.array(ns, dtype=h5py.string_dtype())
        allf = np.concatenate(train)
        std = allf.std(0)
        const = std < 1e-4
        f["stats/mean"] = allf.mean(0).astype(np.float32)
        f["stats/std"] = np.where(const, 1e-4, std).astype(np.float32)
        f["stats/constant_dims"] = const
    return path
