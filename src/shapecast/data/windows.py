"""Training windows over a packed store: past + future frames, random cropping, subsampling.

Subsampling modes (the thesis's 4.3.1.2), applied to the store's frames:
- ``none``: consecutive frames;
- ``even`` / ``odd``: every 2nd frame, starting at an even / odd frame of the sequence;
- ``window-n`` (``window-2``, ``window-3``...): from each block of n frames keep one, chosen at random.

Two ways to draw windows, both deterministic given the seed:
- ``WindowDataset`` (a torch Dataset): item i is window i (``random_crop=False``: the i-th of all
  windows at ``stride``; ``random_crop=True``: a random window drawn from ``(seed, epoch, i)``);
- ``WindowBatchSampler``: whole batches in a few vectorised tensor ops; ``batch(step)`` depends only
  on ``(seed, rank, step)``, so a resumed run sees the same data (the trainer's batches).

Robust inputs (docs/models.md, "Robust inputs and augmentation"): ``std_floor`` bounds the
normalised values (``floored_std``); ``canonical_yaw`` turns each window so that its last observed
frame faces heading 0; ``augment`` (``shapecast.data.augment.Augmentation``) time-reverses, mirrors
and changes the speed of windows, gives them other body shapes, other capture rates and noisy
observed frames, with draws from the same generator as the window itself.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from shapecast.data.augment import (
    Augmentation,
    blend_frames,
    canonical_yaw,
    capture_rate_positions,
    mirror_features,
    rotation_noise,
    sample_frames,
)
from shapecast.data.representation import Representation
from shapecast.data.store import Store
from shapecast.errors import InputError

__all__ = [
    "normalise",
    "denormalise",
    "floored_std",
    "TRANSLATION_STD_FLOOR_M",
    "parse_subsample",
    "window_span",
    "WindowDataset",
    "WindowBatchSampler",
]


def normalise(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """(..., D) -> (x - mean) / std."""
    return (x - mean) / std


def denormalise(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """(..., D) -> x * std + mean."""
    return x * std + mean


TRANSLATION_STD_FLOOR_M = 0.1
"""Floor of the root-translation columns' scale (h36m99 / cmu117), in metres: 100 mm, 1.77 CMU units."""


def floored_std(
    std: torch.Tensor, rep: Representation, floor: float, constant: torch.Tensor | None = None
) -> torch.Tensor:
    """(D,) store std -> (D,) normalisation scale with a variance floor (``floor`` <= 0: ``std`` itself).

    Each joint's 3 exponential-map values share one scale, the larger of ``floor`` (radians) and
    the root mean square of their stds, so a rotation is scaled the same whichever way its axis
    points; each translation column is at least ``TRANSLATION_STD_FLOOR_M`` in its own units.
    Joint-position layouts (``h36m_joints66``, ...): each joint's x y z share one scale likewise,
    at least ``floor`` metres, so a joint's normalised error is its distance over that scale.
    ``constant`` (D,) bool: columns the store marks constant (their stored std of 1 is a
    placeholder) count as std 0. Why: a column that barely moves in training would turn any real
    motion into huge inputs; floored, |(x - mean) / scale| <= (pi + |mean|) / floor for any
    rotation within pi."""
    std = torch.as_tensor(std, dtype=torch.float32)
    if floor <= 0:
        return std
    moving = std if constant is None else torch.where(torch.as_tensor(constant, dtype=torch.bool), 0.0, std)
    out = moving.clone()
    if rep.is_positions:
        cols, floor_units = list(range(rep.dim)), floor / rep.position_unit_m
    else:
        cols, floor_units = list(rep.rotation_dims), floor
    per_joint = moving[cols].reshape(-1, 3).square().mean(-1).sqrt().clamp(min=floor_units)
    out[cols] = per_joint.repeat_interleave(3)
    if rep.translation_dims:
        dims = list(rep.translation_dims)
        out[dims] = moving[dims].clamp(min=TRANSLATION_STD_FLOOR_M / rep.translation_unit_m)
    return out


def parse_subsample(mode: str) -> tuple[str, int]:
    """``none`` / ``even`` / ``odd`` / ``window-n`` -> (kind, n)."""
    if mode in ("none", "even", "odd"):
        return mode, 1 if mode == "none" else 2
    m = re.fullmatch(r"window-?(\d+)", mode)
    if m and int(m[1]) >= 1:
        return "window", int(m[1])
    raise ValueError(f"subsample must be none, even, odd or window-n, got {mode!r}")


def window_span(frames: int, mode: str) -> int:
    """Store frames one window of ``frames`` output frames covers."""
    kind, n = parse_subsample(mode)
    if kind == "none":
        return frames
    if kind in ("even", "odd"):
        return 2 * frames - 1
    return n * frames


def _seed_for(*numbers: int) -> int:
    return int(np.random.SeedSequence([int(x) & 0xFFFFFFFF for x in numbers]).generate_state(1, np.uint64)[0] >> 1)


class WindowDataset(Dataset):
    """Windows of ``past_frames`` + ``future_frames`` (after subsampling) from one split of a store.

    Items are dicts: past (T_in, D), future (T_out, D) float32 (normalised if ``normalise``),
    action (int64, index into ``actions``, -1 if none), sequence (int64, index into ``names``),
    start (int64, first store frame), and for SMPL stores betas (10,).

    weighting: ``windows`` draws every window equally often (long sequences more often);
    ``sequence`` first draws a sequence uniformly, then a window in it (Martinez / the thesis).
    Sequences shorter than one window are skipped with a warning. With ``random_crop`` an epoch
    (``len``) is ``samples_per_epoch``, else the number of windows (``windows`` weighting) or of
    sequences (``sequence`` weighting, the thesis's one random crop per sequence).

    std_floor: normalise by ``floored_std`` (``mean`` / ``std`` are then the values used);
    canonical_yaw: turn each window about +Y so that its last observed frame has heading 0
    (smpl72); augment: random time reversal / mirror / speed / body shape / capture rate /
    observed-frame noise per window (``Augmentation``). A window sped up past the end of its
    sequence starts earlier; a sequence too short for the drawn speed plays at the fastest it allows.
    """

    def __init__(
        self,
        store: Store | str | Path,
        split: str = "train",
        past_frames: int = 50,
        future_frames: int = 25,
        *,
        subsample: str = "none",
        random_crop: bool = True,
        stride: int = 1,
        samples_per_epoch: int | None = None,
        weighting: str = "windows",
        normalise: bool = True,
        zero_root: bool = False,
        zero_translation: bool = False,
        std_floor: float = 0.0,
        canonical_yaw: bool = False,
        augment: Augmentation | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ):
        if past_frames < 1 or future_frames < 0:
            raise ValueError("past_frames must be >= 1 and future_frames >= 0")
        if weighting not in ("windows", "sequence"):
            raise ValueError("weighting must be 'windows' or 'sequence'")
        own = not isinstance(store, Store)
        store = Store(store) if own else store
        try:
            self._load(store, split, zero_root, zero_translation, std_floor)
        finally:
            if own:
                store.close()
        self.split = split
        self.past_frames, self.future_frames = past_frames, future_frames
        self.frames = past_frames + future_frames
        self.subsample = subsample
        self.kind, self.n = parse_subsample(subsample)
        self.span = window_span(self.frames, subsample)
        self.random_crop, self.stride = random_crop, max(int(stride), 1)
        self.weighting, self.seed, self.epoch = weighting, int(seed), 0
        self.normalised = normalise
        if canonical_yaw and self.rep.name != "smpl72":
            raise InputError(
                f"canonical yaw is implemented for smpl72 only, this store is {self.rep.name}", self.store_path
            )
        self.canonical_yaw = canonical_yaw
        self.augment = augment or Augmentation()
        if self.augment.betas_spread and self._all_betas is None:
            raise InputError(
                f"betas_spread draws SMPL body shapes; this store is {self.rep.name}, without betas", self.store_path
            )
        if self.augment.observed_noise_deg and not self.rep.rotation_dims:
            raise InputError(
                f"observed_noise_deg turns rotations; this store holds joint positions ({self.rep.name})",
                self.store_path,
            )
        # Mirroring, speed, capture rates, noise and yaw act on rotations: then batches are
        # normalised after them. Else the frames are normalised once, in place (large splits are
        # held once; batches stay cheap).
        self._normalise_batches = normalise and (canonical_yaw or self.augment.in_rotation_space)
        if normalise and not self._normalise_batches:
            self.data.sub_(self.mean).div_(self.std)
        self._select_sequences()
        self.samples_per_epoch = samples_per_epoch
        self.to(device)

    # --- loading ----------------------------------------------------------------------------
    def _load(self, store: Store, split: str, zero_root: bool, zero_translation: bool, std_floor: float) -> None:
        names = store.split(split)
        if not names:
            raise InputError(f"split {split!r} is empty", store.path)
        self.store_path = store.path
        self.fps = store.fps
        self.representation = store.representation
        self.rep = store.rep
        self.actions = list(store.actions)
        self.mean = torch.as_tensor(store.mean)
        self.std = floored_std(store.std, self.rep, std_floor, torch.as_tensor(store.constant_dims))
        self.all_names = names
        lengths = np.array([store.num_frames(n) for n in names], np.int64)
        flat = np.empty((int(lengths.sum()), store.feature_dim), np.float32)  # one copy of the split
        for name, start, length in zip(names, np.cumsum(lengths) - lengths, lengths):
            flat[start : start + length] = store.features(name)
        data = torch.from_numpy(flat)
        dims = (list(self.rep.root_orientation_dims) if zero_root else []) + (
            list(self.rep.translation_dims) if zero_translation else []
        )
        if dims:
            data[:, dims] = 0
        self.data = data
        self._all_lengths = lengths
        self._all_offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        self._all_actions = np.array([store.action_index(n) for n in names], np.int64)
        self._all_betas = np.stack([store.betas(n) for n in names]).astype(np.float32) if store.is_smpl else None

    def _select_sequences(self) -> None:
        nvalid = self._all_lengths - self.span + 1
        if self.kind in ("even", "odd"):
            parity = 0 if self.kind == "even" else 1
            nvalid = np.maximum((nvalid - parity + 1) // 2, 0)  # starts of the right parity
        keep = nvalid > 0
        short = [n for n, k in zip(self.all_names, keep) if not k]
        if short:
            warnings.warn(
                f"{len(short)} sequence(s) shorter than a window of {self.span} frames skipped (e.g. {short[0]})",
                stacklevel=3,
            )
        if not keep.any():
            raise InputError(
                f"no sequence in split {self.split!r} is long enough for a window of {self.span} frames",
                self.store_path,
            )
        idx = np.flatnonzero(keep)
        self.names = [self.all_names[i] for i in idx]
        self.sequence_ids = idx  # index into all_names
        self.lengths = self._all_lengths[idx]
        self.offsets = self._all_offsets[idx]
        self.nvalid = nvalid[idx]
        self.seq_actions = self._all_actions[idx]
        self.betas = None if self._all_betas is None else self._all_betas[idx]
        self._cum = np.concatenate([[0], np.cumsum(self.nvalid)])

    def to(self, device) -> WindowDataset:
        """Move the frames (and index tables) to ``device``; batches are then gathered there."""
        self.device = torch.device(device)
        self.data = self.data.to(self.device)
        t = lambda a: torch.as_tensor(a, device=self.device)  # noqa: E731
        self._t_offsets, self._t_nvalid, self._t_cum = t(self.offsets), t(self.nvalid), t(self._cum)
        self._t_lengths = t(self.lengths)
        self._t_mean, self._t_std = self.mean.to(self.device), self.std.to(self.device)
        self._t_actions = t(self.seq_actions)
        self._t_betas = None if self.betas is None else t(self.betas)
        self._t_seqids = t(self.sequence_ids)
        self._arange = torch.arange(self.frames, device=self.device)
        return self

    def raw_sequences(self) -> list[torch.Tensor]:
        """Every sequence of the split that holds a window, (T_i, D) in store units, as stored (no
        augmentation; the physics floor's damping is fitted to them)."""
        frames = (
            self.data
            if self._normalise_batches or not self.normalised
            else denormalise(self.data, self._t_mean, self._t_std)
        )
        return [frames[o : o + n] for o, n in zip(self.offsets.tolist(), self.lengths.tolist())]

    # --- sizes ------------------------------------------------------------------------------
    @property
    def num_windows(self) -> int:
        """Distinct windows at stride 1 (before window-n's random choices)."""
        return int(self._cum[-1])

    def __len__(self) -> int:
        if self.random_crop:  # an epoch: every window once on average / every sequence once
            return self.samples_per_epoch or (self.num_windows if self.weighting == "windows" else len(self.names))
        return int(sum((nv + self.stride - 1) // self.stride for nv in self.nvalid))

    # --- drawing ----------------------------------------------------------------------------
    def _starts_to_index(
        self, seq: torch.Tensor, k: torch.Tensor, gen: torch.Generator | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """seq (B,), k-th valid start (B,) -> first store frame (B,), gather index (B, frames):
        int64 rows of ``data``, or float64 fractional rows when ``augment.speed`` is set."""
        if self.kind in ("even", "odd"):
            start = 2 * k + (0 if self.kind == "even" else 1)
            offs = 2 * self._arange
        elif self.kind == "window":
            start = k
            pick = (
                torch.randint(0, self.n, (len(seq), self.frames), generator=gen, device=self.device)
                if self.n > 1
                else 0
            )
            offs = self.n * self._arange + pick
        else:
            start, offs = k, self._arange
        if self.augment.speed is None:
            return start, self._t_offsets[seq, None] + start[:, None] + offs
        lo, hi = (math.log(v) for v in self.augment.speed)
        factor = torch.exp(
            lo + (hi - lo) * torch.rand(len(seq), generator=gen, device=self.device, dtype=torch.float64)
        )
        reach = (
            torch.as_tensor(offs, device=self.device).expand(len(seq), self.frames)[:, -1].double()
        )  # store frames after the first
        last = (self._t_lengths[seq] - 1).double()
        factor = torch.minimum(factor, last / reach)
        first = torch.clamp(torch.minimum(start.double(), last - factor * reach), min=0.0)
        return first.long(), self._t_offsets[seq, None] + first[:, None] + factor[:, None] * offs

    def _gather(self, seq: torch.Tensor, index: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        """seq (B,), index (B, frames) rows of ``data`` (fractional with speed) -> (B, frames, D):
        the frames, or with ``augment.rates`` what a capture at a drawn rate (its first frame at a
        random phase) resampled to the store's rate gives there."""
        if self.augment.rates is None:
            return sample_frames(self.data, index, self.rep) if index.is_floating_point() else self.data[index]
        rates = torch.tensor(self.augment.rates, dtype=torch.float64, device=self.device)
        rate = rates[torch.randint(0, len(rates), (len(seq),), generator=gen, device=self.device)]
        phase = torch.rand(len(seq), generator=gen, device=self.device, dtype=torch.float64)
        first = self._t_offsets[seq, None].double()
        a, b, weight = capture_rate_positions(index.double() - first, rate, self.fps, phase)
        last = (self._t_lengths[seq, None] - 1).double()
        a, b = (first + p.clamp(min=0.0).minimum(last) for p in (a, b))  # the sequence's ends held
        resampled = blend_frames(
            sample_frames(self.data, a, self.rep),
            sample_frames(self.data, b, self.rep),
            weight.to(self.data.dtype),
            self.rep,
        )
        # At or above the store's rate resampling gives the frames back (to the slerp's rounding): kept as they are.
        plain = sample_frames(self.data, index, self.rep) if index.is_floating_point() else self.data[index]
        return torch.where((rate < self.fps)[:, None, None], resampled, plain)

    def _pack(
        self, seq: torch.Tensor, start: torch.Tensor, index: torch.Tensor, gen: torch.Generator | None
    ) -> dict[str, torch.Tensor]:
        window = self._transform(self._gather(seq, index, gen), gen)
        out = {
            "past": window[:, : self.past_frames],
            "future": window[:, self.past_frames :],
            "action": self._t_actions[seq],
            "sequence": self._t_seqids[seq],
            "start": start,
        }
        if self._t_betas is not None:
            betas = self._t_betas[seq]
            if self.augment.betas_spread:
                betas = betas + self.augment.betas_spread * torch.randn(
                    betas.shape, generator=gen, device=self.device, dtype=betas.dtype
                )
            out["betas"] = betas
        return out

    def _transform(self, window: torch.Tensor, gen: torch.Generator | None) -> torch.Tensor:
        """(B, frames, D) gathered windows -> time-reversed, mirrored, observed frames noised,
        canonicalised, normalised (in that order: the heading is that of the last observed frame of
        the window the model sees)."""
        a, batch = self.augment, window.shape[0]
        if a.time_reversal:
            flip = torch.rand(batch, generator=gen, device=self.device) < 0.5
            window = torch.where(flip[:, None, None], window.flip(1), window)
        if a.mirror > 0:
            mirror = torch.rand(batch, generator=gen, device=self.device) < a.mirror
            window = torch.where(mirror[:, None, None], mirror_features(window, self.rep), window)
        if a.observed_noise_deg > 0:
            rot = slice(self.rep.rotation_start, self.rep.rotation_start + 3 * self.rep.num_joints)
            observed = window[:, : self.past_frames, rot]
            noisy = rotation_noise(observed.reshape(*observed.shape[:2], -1, 3), a.observed_noise_deg, gen).reshape(
                observed.shape
            )
            if a.observed_noise_share < 1.0:
                noised = torch.rand(batch, generator=gen, device=self.device) < a.observed_noise_share
                noisy = torch.where(noised[:, None, None], noisy, observed)
            window = window.clone()
            window[:, : self.past_frames, rot] = noisy
        if self.canonical_yaw:
            window = canonical_yaw(window, self.rep, frame=self.past_frames - 1)[0]
        return normalise(window, self._t_mean, self._t_std) if self._normalise_batches else window

    def draw(self, batch_size: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
        """A random batch (B, ...) from generator ``gen`` (on this dataset's device)."""
        if self.weighting == "windows":
            w = torch.randint(0, self.num_windows, (batch_size,), generator=gen, device=self.device)
            seq = torch.searchsorted(self._t_cum, w, right=True) - 1
            k = w - self._t_cum[seq]
        else:
            seq = torch.randint(0, len(self.names), (batch_size,), generator=gen, device=self.device)
            u = torch.rand(batch_size, generator=gen, device=self.device, dtype=torch.float64)
            k = torch.minimum((u * self._t_nvalid[seq]).long(), self._t_nvalid[seq] - 1)
        start, index = self._starts_to_index(seq, k, gen)
        return self._pack(seq, start, index, gen)

    def _generator(self, *key: int) -> torch.Generator:
        g = torch.Generator(device=self.device)
        g.manual_seed(_seed_for(self.seed, *key))
        return g

    def window(self, i: int) -> dict[str, torch.Tensor]:
        """Window i (see the class doc), as a batch of one."""
        if not 0 <= i < len(self):
            raise IndexError(i)
        gen = self._generator(self.epoch, i)
        if self.random_crop:
            return self.draw(1, gen)
        per_seq = (self.nvalid + self.stride - 1) // self.stride
        cum = np.concatenate([[0], np.cumsum(per_seq)])
        s = int(np.searchsorted(cum, i, side="right") - 1)
        seq = torch.tensor([s], device=self.device)
        k = torch.tensor([(i - cum[s]) * self.stride], device=self.device)
        start, index = self._starts_to_index(seq, k, gen)
        return self._pack(seq, start, index, gen)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.window(int(i)).items()}

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        """(..., D) normalised -> store units (identity if the dataset is not normalised)."""
        if not self.normalised:
            return x
        return denormalise(x, self.mean.to(x.device, x.dtype), self.std.to(x.device, x.dtype))


class WindowBatchSampler:
    """Fast random batches: ``batch(step)`` is a function of (seed, rank, step) only, so a resumed
    run sees the same data and each process of a distributed run its own. The dataset's
    augmentation draws from the same per-step generator as the windows.

    >>> sampler = WindowBatchSampler(dataset, batch_size=256, seed=0)
    >>> for step, batch in zip(range(start_step, steps), sampler.iterate(start_step)): ...
    """

    def __init__(self, dataset: WindowDataset, batch_size: int = 256, seed: int | None = None, rank: int = 0):
        self.dataset = dataset
        self.batch_size = int(batch_size)
        self.seed = dataset.seed if seed is None else int(seed)
        self.rank = int(rank)

    def batch(self, step: int) -> dict[str, torch.Tensor]:
        """``WindowDataset.draw``'s batch of ``step``: past (B, T_in, D), future (B, T_out, D), action (B,), ..."""
        gen = torch.Generator(device=self.dataset.device)
        gen.manual_seed(_seed_for(self.seed, self.rank, step))
        return self.dataset.draw(self.batch_size, gen)

    def iterate(self, start_step: int = 0) -> Iterator[dict[str, torch.Tensor]]:
        step = start_step
        while True:
            yield self.batch(step)
            step += 1

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        return self.iterate(0)
