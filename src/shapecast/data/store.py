"""The packed HDF5 store (schema version 1 of docs/architecture.md): writer and reader.

Compression (``none`` by default, ``lzf``, ``gzip[:level]``) buys little on motion: float32 angles
compress to ~0.9 of their size (gzip+shuffle on the CMU sample store) at 3-15x the write time.

``StoreWriter`` streams: each ``add`` writes one sequence to a temporary file and folds it into
running statistics, so packing never holds more than one sequence; ``finish`` writes the splits,
the mean/std and renames the file into place (nothing half-written is ever left at ``path``).

Statistics: per-column mean and population std (numpy's default, as the benchmark code) over the
``stats_over`` set (``train`` or ``all``), merged exactly across sequences in float64. Columns
whose std is below 1e-4 are constant: ``/stats/constant_dims`` marks them and their std is set to
1.0 as the benchmark code does, so (un)normalising leaves them unchanged.
"""

from __future__ import annotations

import contextlib
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import h5py
import numpy as np

from shapecast._version import __version__
from shapecast.data.motion import Motion, SkeletonMotion
from shapecast.data.representation import Representation, get_representation
from shapecast.errors import InputError
from shapecast.fileio import atomic_path
from shapecast.geometry.skeleton import Skeleton

__all__ = ["StoreWriter", "Store", "StoredSequence", "RunningStats", "STORE_FORMAT", "STORE_VERSION", "CONSTANT_STD"]

STORE_FORMAT = "shapecast-store"
STORE_VERSION = 1
CONSTANT_STD = 1e-4
_STR = h5py.string_dtype("utf-8")
_SEQUENCE_ATTRS = ("subject", "action", "subaction", "gender", "source")


class RunningStats:
    """Exact streaming per-column mean / population variance (Chan et al.'s pairwise merge)."""

    def __init__(self, dim: int):
        self.n = 0
        self.mean = np.zeros(dim, np.float64)
        self.m2 = np.zeros(dim, np.float64)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        n_b = x.shape[0]
        if n_b == 0:
            return
        mean_b = x.mean(0)
        m2_b = ((x - mean_b) ** 2).sum(0)
        n = self.n + n_b
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (n_b / n)
        self.m2 = self.m2 + m2_b + delta**2 * (self.n * n_b / n)
        self.n = n

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mean, std with constant columns set to 1, constant mask), float32/bool (D,)."""
        std = np.sqrt(self.m2 / max(self.n, 1))
        constant = std < CONSTANT_STD
        std = np.where(constant, 1.0, std)
        return self.mean.astype(np.float32), std.astype(np.float32), constant


def _compression_kwargs(compression: str | None) -> dict:
    if compression in (None, "none"):
        return {}
    if compression == "lzf":
        return {"compression": "lzf", "shuffle": True}
    m = re.fullmatch(r"gzip(?::([0-9]))?", compression)
    if m:
        return {"compression": "gzip", "compression_opts": int(m[1] or 4), "shuffle": True}
    raise InputError(f"unknown compression {compression!r} (none, lzf, gzip, gzip:0..9)")


class StoreWriter:
    """Write a store sequence by sequence.

    >>> with StoreWriter("data.h5", kind="cmu", representation="cmu117", fps=25) as w:
    ...     w.add("train.walking.walking_1", features, split="train", action="walking")
    ...     w.finish()          # splits from the ``split`` given to add, stats over train

    Leaving the ``with`` block without ``finish`` (or by an exception) leaves no file.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        kind: str,
        representation: str,
        fps: float,
        acknowledgement: str = "",
        compression: str | None = "none",
        actions: list[str] | tuple[str, ...] | None = None,
        attrs: dict | None = None,
    ):
        self.path = Path(path)
        self.rep: Representation = get_representation(representation)
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)
        self._compression = _compression_kwargs(compression)
        self._actions_order = list(actions) if actions is not None else None
        self._stack = contextlib.ExitStack()
        self._tmp = self._stack.enter_context(atomic_path(self.path, suffix=".h5"))
        self._file = self._stack.enter_context(h5py.File(self._tmp, "w"))
        self._seq = self._file.create_group("sequences")
        self._splits: dict[str, list[str]] = {}
        self._stats = {"train": RunningStats(self.rep.dim), "all": RunningStats(self.rep.dim)}
        self._actions: set[str] = set()
        self.num_frames = 0
        self.finished = False
        a = self._file.attrs
        a["format"] = STORE_FORMAT
        a["version"] = STORE_VERSION
        a["kind"] = kind
        a["representation"] = self.rep.name
        a["skeleton"] = self.rep.skeleton_name
        a["fps"] = self.fps
        a["feature_dim"] = self.rep.dim
        a["acknowledgement"] = acknowledgement
        a["created_by"] = f"shapecast {__version__}"
        for key, value in (attrs or {}).items():
            a[key] = value
        if self.rep.skeleton_name != "smpl24":
            self._write_skeleton(self.rep.skeleton())

    def _write_skeleton(self, skeleton: Skeleton) -> None:
        g = self._file.create_group("skeleton")
        g["parents"] = np.asarray(skeleton.parents, np.int64)
        g["offsets_m"] = np.asarray(skeleton.offsets_m, np.float64)
        g.create_dataset("joint_names", data=list(skeleton.joint_names), dtype=_STR)

    def __len__(self) -> int:
        return len(self._seq)

    def add(
        self,
        name: str,
        features: np.ndarray,
        *,
        trans: np.ndarray | None = None,
        betas: np.ndarray | None = None,
        split: str | None = None,
        fps: float | None = None,
        **attrs,
    ) -> None:
        """Add one sequence: features (T, D) of the store's representation; for smpl72 also
        trans (T, 3) metres and betas (10,). ``split`` names the split it joins (or None).
        ``attrs``: subject, action, subaction, gender, source and any extra plain values."""
        if self.finished:
            raise RuntimeError("store already finished")
        if "/" in name or not name or name in self._seq:
            raise ValueError(f"bad or duplicate sequence name {name!r}")
        if fps is not None and abs(fps - self.fps) > 1e-6:
            raise ValueError(f"sequence {name} is at {fps} fps, the store at {self.fps}; resample first")
        features = np.asarray(features, np.float32)
        where = attrs.get("source") or name
        if features.ndim != 2 or features.shape[1] != self.rep.dim or features.shape[0] < 1:
            raise InputError(f"features must be (T >= 1, {self.rep.dim}), got {features.shape}", where)
        if not np.isfinite(features).all():
            raise InputError("features contain NaN or Inf", where)
        g = self._seq.create_group(name)
        g.create_dataset(
            "features",
            data=features,
            chunks=(min(len(features), 1024), self.rep.dim) if self._compression else None,
            **self._compression,
        )
        if self.rep.skeleton_name == "smpl24":
            t = features.shape[0]
            trans = np.zeros((t, 3), np.float32) if trans is None else np.asarray(trans, np.float32)
            betas = np.zeros(10, np.float32) if betas is None else np.asarray(betas, np.float32).reshape(-1)[:10]
            if trans.shape != (t, 3) or betas.shape != (10,):
                raise InputError(f"trans must be ({t}, 3) and betas (10,), got {trans.shape}, {betas.shape}", where)
            g.create_dataset("trans", data=trans)  # (T, 3): too small to gain from compression
            g["betas"] = betas
        for key in _SEQUENCE_ATTRS:
            g.attrs[key] = str(attrs.pop(key, "") or "")
        g.attrs["fps"] = self.fps
        for key, value in attrs.items():
            g.attrs[key] = value
        action = g.attrs["action"]
        if action:
            self._actions.add(action)
        self._stats["all"].add(features)
        if split is not None:
            self._splits.setdefault(split, []).append(name)
            if split == "train":
                self._stats["train"].add(features)
        self.num_frames += features.shape[0]

    def add_motion(self, name: str, motion: Motion | SkeletonMotion, split: str | None = None, **attrs) -> None:
        """Add a Motion (smpl72 stores) or SkeletonMotion (of the store's representation)."""
        if motion.representation != self.rep.name:
            raise ValueError(f"{motion.representation} motion cannot go into a {self.rep.name} store")
        if motion.representation == Motion.representation:
            base = dict(subject=motion.subject, action=motion.action, gender=motion.gender, source=motion.source)
            arrays = dict(trans=motion.trans, betas=motion.betas)
        else:
            base = dict(subject=motion.subject, action=motion.action, subaction=motion.subaction, source=motion.source)
            arrays = {}
        base.update(attrs)
        self.add(name, motion.features, split=split, fps=motion.fps, **arrays, **base)

    def finish(self, splits: dict[str, list[str]] | None = None, stats_over: str = "train") -> Path:
        """Write splits (given, or those collected by ``add``), stats, and move the file into place.

        With explicit ``splits`` and ``stats_over="train"``, the train statistics are recomputed
        from the written train sequences."""
        if stats_over not in ("train", "all"):
            raise ValueError("stats_over must be 'train' or 'all'")
        if len(self._seq) == 0:
            raise InputError("no sequences to store", self.path)
        if splits is not None:
            missing = [n for names in splits.values() for n in names if n not in self._seq]
            if missing:
                raise ValueError(f"splits name unknown sequences: {missing[:3]}")
            self._splits = {k: list(v) for k, v in splits.items()}
            if stats_over == "train":
                self._stats["train"] = RunningStats(self.rep.dim)
                for n in self._splits.get("train", []):
                    self._stats["train"].add(self._seq[n]["features"][()])
        stats = self._stats[stats_over]
        if stats.n == 0:
            raise InputError(
                f"no sequence in the '{stats_over}' split to compute statistics over (use --stats all?)", self.path
            )
        g = self._file.create_group("splits")
        for split, names in self._splits.items():
            g.create_dataset(split, data=names, dtype=_STR)
        mean, std, constant = stats.result()
        s = self._file.create_group("stats")
        s["mean"], s["std"], s["constant_dims"] = mean, std, constant
        self._file.attrs["stats_over"] = stats_over
        order = self._actions_order or []
        self._file.attrs["actions"] = [a for a in order if a in self._actions] + sorted(self._actions - set(order))
        self.finished = True
        self._stack.close()  # closes the HDF5 file, then renames it onto path
        return self.path

    def __enter__(self) -> StoreWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.finished:
            self.abort(exc)

    def abort(self, exc: BaseException | None = None) -> None:
        """Drop the unfinished store: close the HDF5 file and delete the temporary file."""
        if self.finished:
            return
        self.finished = True
        exc = exc if exc is not None else RuntimeError("store writer closed before finish()")
        self._stack.__exit__(type(exc), exc, exc.__traceback__)


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray) and value.shape == ():
        return _text(value.item())
    return str(value)


@dataclass
class StoredSequence:
    """One stored sequence; arrays are read on first access."""

    store: Store
    name: str
    attrs: dict = field(default_factory=dict)

    @property
    def features(self) -> np.ndarray:
        return self.store.features(self.name)

    @property
    def trans(self) -> np.ndarray | None:
        return self.store.trans(self.name)

    @property
    def betas(self) -> np.ndarray | None:
        return self.store.betas(self.name)

    @property
    def num_frames(self) -> int:
        return self.store.num_frames(self.name)

    def __getattr__(self, key):
        if key in ("subject", "action", "subaction", "gender", "source"):
            return self.attrs.get(key, "")
        raise AttributeError(key)


class Store:
    """Read a packed store. Usable as a context manager; opens the file read-only.

    Properties: fps, kind, representation (name), rep (Representation), feature_dim, skeleton_name,
    skeleton (Skeleton; SMPL: the mean shape), stats_over, acknowledgement, actions, splits
    ({split: [names]}), mean / std / constant_dims (D,), canonical_smpl.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError("store not found", self.path)
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as e:
            raise InputError(f"not a readable HDF5 file ({e})", self.path) from None
        a = self._file.attrs
        if _text(a.get("format", "")) != STORE_FORMAT:
            self._file.close()
            raise InputError("HDF5 file is not a shapecast store (no format attribute)", self.path)
        version = a.get("version")
        if version is None or int(version) != STORE_VERSION:
            self._file.close()
            raise InputError(f"store version {version} is not {STORE_VERSION}", self.path)
        for key in ("sequences", "splits", "stats"):
            if key not in self._file:
                self._file.close()
                raise InputError(f"store lacks /{key} (unfinished or damaged)", self.path)
        try:
            self.fps = float(a["fps"])
            self.kind = _text(a["kind"])
            self.representation = _text(a["representation"])
            self.rep = get_representation(self.representation)
            self.feature_dim = int(a["feature_dim"])
            self.skeleton_name = _text(a["skeleton"])
        except KeyError as e:
            self._file.close()
            raise InputError(f"store lacks or has an unknown {e}", self.path) from None
        if self.feature_dim != self.rep.dim:
            self._file.close()
            raise InputError(
                f"feature_dim {self.feature_dim} does not match {self.representation} ({self.rep.dim})", self.path
            )
        self.stats_over = _text(a.get("stats_over", ""))
        self.acknowledgement = _text(a.get("acknowledgement", ""))
        self.created_by = _text(a.get("created_by", ""))
        # SMPL poses in the canonical form of ``shapecast.retarget.canonical`` (retargeted mocap).
        self.canonical_smpl = bool(a.get("canonical_smpl", False))
        self.actions = [_text(x) for x in a.get("actions", [])]
        self._seq = self._file["sequences"]
        self._names = sorted(self._seq.keys())
        self._attrs_cache: dict[str, dict] = {}

    # --- whole-store metadata -------------------------------------------------------------
    @cached_property
    def splits(self) -> dict[str, list[str]]:
        return {k: [_text(x) for x in v[()]] for k, v in self._file["splits"].items()}

    def split(self, name: str) -> list[str]:
        """Sequence names of one split (``train``, ``test``, ``val``...); ``all``, where the store
        has no split of that name, is every sequence."""
        if name == "all" and name not in self.splits:
            return list(self._names)
        try:
            return self.splits[name]
        except KeyError:
            raise InputError(
                f"store has no split {name!r} (has: {', '.join(self.splits) or 'none'})", self.path
            ) from None

    def sequence_names(self, split: str | None = None) -> list[str]:
        return list(self._names) if split is None else self.split(split)

    @cached_property
    def mean(self) -> np.ndarray:
        return self._file["stats/mean"][()].astype(np.float32)

    @cached_property
    def std(self) -> np.ndarray:
        return self._file["stats/std"][()].astype(np.float32)

    @cached_property
    def constant_dims(self) -> np.ndarray:
        return self._file["stats/constant_dims"][()].astype(bool)

    @cached_property
    def skeleton(self) -> Skeleton:
        if "skeleton" in self._file:
            g = self._file["skeleton"]
            return Skeleton(
                self.skeleton_name,
                tuple(_text(x) for x in g["joint_names"][()]),
                tuple(int(p) for p in g["parents"][()]),
                g["offsets_m"][()].astype(np.float64),
            )
        return self.rep.skeleton()

    @property
    def is_smpl(self) -> bool:
        return self.skeleton_name == "smpl24"

    # --- per sequence ---------------------------------------------------------------------
    def _group(self, name: str) -> h5py.Group:
        try:
            return self._seq[name]
        except KeyError:
            raise InputError(f"store has no sequence {name!r}", self.path) from None

    def features(self, name: str) -> np.ndarray:
        """(T, D) float32."""
        return self._group(name)["features"][()]

    def trans(self, name: str) -> np.ndarray | None:
        """(T, 3) metres for SMPL stores, else None."""
        g = self._group(name)
        return g["trans"][()] if "trans" in g else None

    def betas(self, name: str) -> np.ndarray | None:
        """(10,) for SMPL stores, else None."""
        g = self._group(name)
        return g["betas"][()] if "betas" in g else None

    def num_frames(self, name: str) -> int:
        return int(self._group(name)["features"].shape[0])

    def attrs(self, name: str) -> dict:
        if name not in self._attrs_cache:
            self._attrs_cache[name] = {
                k: (
                    _text(v)
                    if isinstance(v, (bytes, str))
                    else (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                )
                for k, v in self._group(name).attrs.items()
            }
        return dict(self._attrs_cache[name])

    def sequence(self, name: str) -> StoredSequence:
        return StoredSequence(self, name, self.attrs(name))

    def action_index(self, name: str) -> int:
        """Index of the sequence's action in ``actions`` (-1 if it has none)."""
        action = self.attrs(name).get("action", "")
        return self.actions.index(action) if action in self.actions else -1

    def motion(self, name: str) -> Motion | SkeletonMotion:
        """The sequence as a Motion (smpl72) or SkeletonMotion."""
        a = self.attrs(name)
        feats = self.features(name)
        try:
            if self.is_smpl:
                return Motion(
                    poses=feats.reshape(-1, 24, 3),
                    betas=self.betas(name),
                    trans=self.trans(name),
                    fps=self.fps,
                    gender=a.get("gender") or "neutral",
                    subject=a.get("subject", ""),
                    action=a.get("action", ""),
                    source=a.get("source", ""),
                )
            return SkeletonMotion(
                feats,
                self.representation,
                self.fps,
                subject=a.get("subject", ""),
                action=a.get("action", ""),
                subaction=str(a.get("subaction", "")),
                source=a.get("source", ""),
            )
        except InputError as e:  # the bad values are in this store, not in the file the sequence came from
            raise InputError(f"sequence {name!r}: {e.problem}", self.path) from None

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: str) -> bool:
        return name in self._seq
