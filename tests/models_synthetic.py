"""A small synthetic packed store, written with the project's StoreWriter, for the model and
training tests: smooth periodic smpl72 motion, one frequency band per action, train/test splits."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapecast.data.store import StoreWriter


def synthetic_features(frames: int, action: int, seed: int, dim: int = 72) -> np.ndarray:
    """(frames, dim) float32: per column a sinusoid whose frequency depends on the action; the
    last joint constant (real stores have constant columns)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / 25.0
    freq = (0.5 + action) * (0.8 + 0.4 * rng.random(dim))
    phase = rng.random(dim) * 2 * np.pi
    amp = 0.1 + 0.3 * rng.random(dim)
    feats = amp * np.sin(2 * np.pi * freq * t + phase) + 0.2 * rng.standard_normal(dim)
    feats[:, -3:] = 0.05
    return feats.astype(np.float32)


def write_synthetic_store(path: Path, actions=("walking", "jumping"), per_split=None, frames: int = 160) -> Path:
    per_split = per_split or {"train": 3, "test": 1}
    seed = 0
    with StoreWriter(path, kind="amass", representation="smpl72", fps=25.0, compression=None) as w:
        for split, count in per_split.items():
            for a, action in enumerate(actions):
                for i in range(count):
                    trans = np.stack([np.linspace(0, 1, frames), np.full(frames, 0.9), np.zeros(frames)], 1).astype(
                        np.float32
                    )
                    w.add(
                        f"{split}.{action}.{i}",
                        synthetic_features(frames, a, seed),
                        trans=trans,
                        betas=np.zeros(10, np.float32),
                        split=split,
                        subject=f"s{i}",
                        action=action,
                        subaction=str(i),
                        gender="neutral",
                        source="synthetic",
                    )
                    seed += 1
        w.finish()
    return path
