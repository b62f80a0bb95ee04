"""Training windows from a packed store (architecture.md, schema 1), normalised, in memory.

Windows are drawn uniformly over every (sequence, start) pair of a split, from a generator the
trainer seeds per (seed, rank, step): a step's batch depends on nothing else, which makes
``--resume`` exact and gives every DDP rank its own stream of windows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch

from shapecast.data.representation import Representation, get_representation
from shapecast.errors import InputError

__all__ = ["StoreData", "open_store", "WindowSampler", "subsample_stride"]


@dataclass
class StoreData:
    """What training needs from a store: normalised sequences per split and the metadata.

    mean, std, constant_dims: (D,) the store's normalisation statistics.
    actions: sorted action names over all sequences (index = action id for the one-hot).
    """

    path: str
    representation: Representation
    fps: float
    mean: torch.Tensor
    std: torch.Tensor
    constant_dims: torch.Tensor
    actions: list[str]
    _file: h5py.File

    def split(self, name: str, actions: list[str] | None = None) -> tuple[list[torch.Tensor], list[int], list[str]]:
        """-> (normalised (T_i, D) float32 tensors, action ids, sequence names) of split ``name``."""
        if f"splits/{name}" not in self._file:
            have = ", ".join(self._file["splits"]) if "splits" in self._file else "none"
            raise InputError(f"store has no split {name!r} (splits: {have})", self.path)
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in self._file[f"splits/{name}"][()]]
        seqs, ids, kept = [], [], []
        for seq_name in names:
            key = f"sequences/{seq_name}"
            if key not in self._file:
                raise InputError(f"split {name!r} names missing sequence {seq_name!r}", self.path)
            group = self._file[key]
            action = _attr_str(group.attrs.get("action", ""))
            if actions is not None and action not in actions:
                continue
            feats = np.asarray(group["features"][()], dtype=np.float32)
            if feats.ndim != 2 or feats.shape[1] != self.representation.dim:
                raise InputError(f"{key}/features is {feats.shape}, expected (T, {self.representation.dim})", self.path)
            if not np.isfinite(feats).all():
                raise InputError(f"{key}/features contains NaN or Inf", self.path)
            seqs.append((torch.from_numpy(feats) - self.mean) / self.std)
            ids.append(self.actions.index(action))
            kept.append(seq_name)
        if not seqs:
            raise InputError(f"split {name!r} has no sequences" + (f" of actions {actions}" if actions else ""), self.path)
        return seqs, ids, kept

    def close(self) -> None:
        self._file.close()


def _attr_str(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def open_store(path: str | Path) -> StoreData:
    """Open a packed store and read its metadata and statistics (sequences are read per split)."""
    path = Path(path)
    if not path.is_file():
        raise InputError("store not found", path)
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise InputError("not an HDF5 file (truncated or foreign)", path) from None
    try:
        if _attr_str(f.attrs.get("format", "")) != "shapecast-store":
            raise InputError("not a shapecast store (attribute format != 'shapecast-store')", path)
        if int(f.attrs.get("version", -1)) != 1:
            raise InputError(f"unsupported store version {f.attrs.get('version')}", path)
        for key in ("stats/mean", "stats/std", "sequences", "splits"):
            if key not in f:
                raise InputError(f"store lacks {key}", path)
        try:
            rep = get_representation(_attr_str(f.attrs["representation"]))
        except KeyError as e:
            raise InputError(str(e.args[0]) if e.args else "store lacks attribute representation", path) from None
        mean = torch.from_numpy(np.asarray(f["stats/mean"][()], np.float32))
        std = torch.from_numpy(np.asarray(f["stats/std"][()], np.float32))
        const = f["stats/constant_dims"][()] if "stats/constant_dims" in f else np.zeros(rep.dim, bool)
        if mean.shape != (rep.dim,) or std.shape != (rep.dim,) or not bool((std > 0).all()):
            raise InputError(f"stats/mean and stats/std must be ({rep.dim},) with std > 0", path)
        actions = sorted({_attr_str(g.attrs.get("action", "")) for g in f["sequences"].values()})
        return StoreData(str(path), rep, float(f.attrs["fps"]), mean, std, torch.from_numpy(np.asarray(const, bool)), actions, f)
    except BaseException:
        f.close()
        raise


def subsample_stride(subsample: str) -> int:
    """none -> 1; even / odd -> 2; window-N -> N."""
    if subsample == "none":
        return 1
    if subsample in ("even", "odd"):
        return 2
    if subsample.startswith("window-") and subsample[7:].isdigit() and int(subsample[7:]) >= 1:
        return int(subsample[7:])
    raise ValueError(f"subsample must be none, even, odd or window-N, got {subsample!r}")


class WindowSampler:
    """Windows of ``length`` frames (after subsampling) from normalised sequences.

    subsample: none; even / odd (frames of that parity); window-N (thesis 4.3.1.2: of every block of
    N consecutive frames keep one, chosen at random; fixed validation windows keep the first).
    """

    def __init__(self, sequences: list[torch.Tensor], action_ids: list[int], length: int, subsample: str = "none"):
        self.stride = subsample_stride(subsample)
        self.subsample = subsample
        self.length = length
        span = length * self.stride
        self.sequences = [s for s in sequences if s.shape[0] >= span]
        self.action_ids = torch.tensor([a for s, a in zip(sequences, action_ids) if s.shape[0] >= span], dtype=torch.long)
        if not self.sequences:
            longest = max(s.shape[0] for s in sequences)
            raise InputError(f"no sequence has the {span} frames a window needs (longest: {longest})")
        starts = torch.tensor([s.shape[0] - span + 1 for s in self.sequences])
        if subsample in ("even", "odd"):
            starts = (starts + 1) // 2  # starts of one parity
        self._counts = torch.cumsum(starts, 0)

    @property
    def num_windows(self) -> int:
        return int(self._counts[-1])

    def _window(self, index: int, phases: torch.Tensor | None) -> tuple[torch.Tensor, int]:
        seq = int(torch.searchsorted(self._counts, torch.tensor(index), right=True))
        start = index - (int(self._counts[seq - 1]) if seq else 0)
        if self.subsample in ("even", "odd"):
            start = 2 * start + (self.subsample == "odd")
        frames = start + torch.arange(self.length) * self.stride
        if phases is not None and self.subsample.startswith("window-"):
            frames = frames + phases
        return self.sequences[seq][frames], int(self.action_ids[seq])

    def draw(self, generator: torch.Generator, batch: int, time_reversal: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """-> windows (batch, length, D), action ids (batch,), drawn with ``generator`` only."""
        index = torch.randint(self.num_windows, (batch,), generator=generator)
        phases = torch.randint(self.stride, (batch, self.length), generator=generator)
        flips = torch.rand(batch, generator=generator) < 0.5
        out, acts = zip(*(self._window(int(i), p) for i, p in zip(index, phases)))
        windows = torch.stack(out)
        if time_reversal:
            windows = torch.where(flips[:, None, None], windows.flip(1), windows)
        return windows, torch.tensor(acts)

    def fixed(self, count: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The same ``count`` windows for every call with ``seed`` (all windows if fewer exist)."""
        generator = torch.Generator().manual_seed(seed)
        if count >= self.num_windows:
            index = torch.arange(self.num_windows)
        else:
            index = torch.randperm(self.num_windows, generator=generator)[:count].sort().values
        out, acts = zip(*(self._window(int(i), None) for i in index))
        return torch.stack(out), torch.tensor(acts)
