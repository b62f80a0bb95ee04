"""Evaluation protocols by name: which test windows, how many frames observed and predicted, which horizons.

``martinez8`` and ``mao256`` draw their windows exactly as the published Human3.6M protocols
(``../shared/docs/benchmarks.md`` sections 1-2): per action, a fresh
``numpy.random.RandomState(1234567890)`` draws alternately ``randint(16, T1 - 150)`` for
sub-action 1 and ``randint(16, T2 - 150)`` for sub-action 2 (T: 25 fps lengths); a draw ``i``
observes frames ``i .. i+49`` and predicts ``i+50 .. i+74``. ``thesis1000`` draws 1000 windows
per action uniformly over all of the action's test windows (50 + 50 frames, the thesis's test),
``all`` takes every window with a stride (AMASS style).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = [
    "SRNN_SEED",
    "SequenceRef",
    "Window",
    "Protocol",
    "PROTOCOLS",
    "get_protocol",
    "srnn_draws",
    "horizon_frames",
]

SRNN_SEED = 1234567890
"""The fixed seed of the SRNN/Martinez test windows, reused by every later paper."""

_DEFAULT_HORIZONS_MS = (80, 160, 320, 400, 560, 1000)


@dataclass(frozen=True)
class SequenceRef:
    """A test sequence as the protocols see it: its store name, labels and length in frames."""

    name: str
    action: str
    num_frames: int
    subject: str = ""
    subaction: str = ""


@dataclass(frozen=True)
class Window:
    """One test window: the observed frames are ``start .. start + observed - 1`` of ``sequence``."""

    sequence: str
    start: int


def srnn_draws(length_1: int, length_2: int, rounds: int, seed: int = SRNN_SEED) -> list[tuple[int, int]]:
    """The SRNN/Martinez window draws: ``rounds`` times sub-action 1 then sub-action 2.

    length_1, length_2: frame counts (25 fps) of the two sub-action sequences.
    Returns [(subaction, i), ...] of length 2 * rounds in draw order; ``i`` is the draw, the
    observed frames of the window are ``i .. i + 49``.
    """
    rng = np.random.RandomState(seed)
    draws = []
    for _ in range(rounds):
        draws.append((1, int(rng.randint(16, length_1 - 150))))
        draws.append((2, int(rng.randint(16, length_2 - 150))))
    return draws


def horizon_frames(horizon_ms: float, fps: float) -> int:
    """A horizon in ms -> the number of predicted frames it covers (80 ms at 25 fps -> 2, i.e. the
    predicted frame of 0-based index 1)."""
    frames = round(horizon_ms * fps / 1000.0)
    if frames < 1 or not math.isclose(frames, horizon_ms * fps / 1000.0, abs_tol=1e-6):
        raise ValueError(f"horizon {horizon_ms} ms is not a whole number of frames at {fps} fps")
    return frames


def _group(sequences: list[SequenceRef]) -> dict[str, list[SequenceRef]]:
    groups: dict[str, list[SequenceRef]] = {}
    for s in sorted(sequences, key=lambda s: (s.action, s.subject, s.subaction, s.name)):
        groups.setdefault(s.action, []).append(s)
    return groups


@dataclass(frozen=True)
class Protocol:
    """A named protocol. ``observed_frames`` + ``predicted_frames`` frames per window at ``fps``
    (None: any fps), scored at ``horizons_ms``.

    kind: ``srnn`` (the seeded Human3.6M draws, ``rounds`` per action), ``random`` (``count``
    uniform windows per action, ``seed``) or ``strided`` (every window, ``stride`` frames apart).
    mpjpe_joints: {skeleton name: joints MPJPE averages over}; skeletons not named: all joints.
    """

    name: str
    kind: str
    observed_frames: int
    predicted_frames: int
    horizons_ms: tuple[float, ...] = _DEFAULT_HORIZONS_MS
    fps: float | None = 25.0
    rounds: int = 4
    count: int = 1000
    seed: int = SRNN_SEED
    stride: int = 5
    mpjpe_joints: dict[str, tuple[int, ...]] = field(default_factory=dict, compare=False)
    description: str = field(default="", compare=False)

    @property
    def window_frames(self) -> int:
        return self.observed_frames + self.predicted_frames

    def horizon_indices(self, fps: float) -> dict[float, int]:
        """{horizon_ms: 0-based predicted-frame index}; every horizon must lie in the predicted window."""
        out = {}
        for h in self.horizons_ms:
            n = horizon_frames(h, fps)
            if n > self.predicted_frames:
                raise ValueError(f"protocol {self.name}: horizon {h} ms needs {n} frames, it predicts {self.predicted_frames}")
            out[h] = n - 1
        return out

    def windows(self, sequences: list[SequenceRef]) -> dict[str, list[Window]]:
        """Test sequences -> {action: windows}. Actions the protocol cannot serve (a missing
        sub-action file, sequences too short) are skipped with a ``UserWarning`` naming them."""
        out: dict[str, list[Window]] = {}
        for action, group in _group(sequences).items():
            wins = getattr(self, f"_windows_{self.kind}")(action, group)
            if wins:
                out[action] = wins
        return out

    def _windows_srnn(self, action: str, group: list[SequenceRef]) -> list[Window]:
        wins: list[Window] = []
        by_subject: dict[str, dict[str, SequenceRef]] = {}
        for s in group:
            by_subject.setdefault(s.subject, {})[str(s.subaction)] = s
        for subject, subs in sorted(by_subject.items()):
            label = f"{action!r}" + (f" of subject {subject}" if subject else "")
            missing = [k for k in ("1", "2") if k not in subs]
            if missing:
                warnings.warn(f"{self.name}: skipping {label}: no sub-action {' or '.join(missing)} in the test set", stacklevel=3)
                continue
            s1, s2 = subs["1"], subs["2"]
            short = [s.name for s in (s1, s2) if s.num_frames - 150 <= 16]
            if short:
                warnings.warn(f"{self.name}: skipping {label}: {', '.join(short)} shorter than 167 frames", stacklevel=3)
                continue
            for sub, i in srnn_draws(s1.num_frames, s2.num_frames, self.rounds, self.seed):
                # The draw i is the first observed frame when 50 are observed; other input
                # lengths end at the same frame, i + 49 (Mao: start i + 50 - input_n).
                wins.append(Window((s1 if sub == 1 else s2).name, i + 50 - self.observed_frames))
        return wins

    def _windows_random(self, action: str, group: list[SequenceRef]) -> list[Window]:
        counts = np.array([max(s.num_frames - self.window_frames + 1, 0) for s in group])
        if counts.sum() == 0:
            warnings.warn(f"{self.name}: skipping {action!r}: no sequence has {self.window_frames} frames", stacklevel=3)
            return []
        rng = np.random.RandomState(self.seed)
        flat = rng.randint(0, counts.sum(), size=self.count)  # uniform over every window of the action
        ends = np.cumsum(counts)
        seq = np.searchsorted(ends, flat, side="right")
        starts = flat - (ends[seq] - counts[seq])
        return [Window(group[k].name, int(i)) for k, i in zip(seq, starts)]

    def _windows_strided(self, action: str, group: list[SequenceRef]) -> list[Window]:
        wins = [Window(s.name, i) for s in group for i in range(0, s.num_frames - self.window_frames + 1, self.stride)]
        if not wins:
            warnings.warn(f"{self.name}: skipping {action!r}: no sequence has {self.window_frames} frames", stacklevel=3)
        return wins


PROTOCOLS: dict[str, Protocol] = {
    p.name: p
    for p in (
        Protocol(
            "martinez8", "srnn", 50, 25, rounds=4,
            description="Human3.6M Euler protocol of Martinez et al. 2017: 8 seeded windows per action, 50 + 25 frames",
        ),
        Protocol(
            "mao256", "srnn", 50, 25, horizons_ms=(80, 160, 320, 400, 560, 720, 880, 1000), rounds=128,
            description="Human3.6M 3D protocol of Mao et al.: 256 seeded windows per action, 50 + 25 frames, MPJPE",
        ),
        Protocol(
            "thesis1000", "random", 50, 50, horizons_ms=(80, 160, 320, 400, 560, 1000, 2000), count=1000,
            description="the seed thesis's test: 1000 random windows per action, 50 + 50 frames",
        ),
        Protocol(
            "all", "strided", 50, 25, stride=5, mpjpe_joints={"smpl24": tuple(range(4, 22))},
            description="every window, stride 5 frames (AMASS style), 50 + 25 frames",
        ),
    )
}  # fmt: skip


def get_protocol(name: str, stride: int | None = None) -> Protocol:
    """A protocol by name; ``all`` takes an optional ``stride`` (also written ``all:10``)."""
    base, _, arg = name.partition(":")
    try:
        proto = PROTOCOLS[base]
    except KeyError:
        raise ValueError(f"unknown protocol {name!r}; available: {', '.join(PROTOCOLS)}") from None
    if arg:
        stride = int(arg)
    if stride is not None:
        if proto.kind != "strided" or stride < 1:
            raise ValueError(f"a stride >= 1 applies to protocol 'all' only, got {name!r} with stride {stride}")
        proto = replace(proto, name=f"all:{stride}", stride=stride)
    return proto
