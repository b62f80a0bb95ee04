"""Evaluation protocols by name: which test windows, how many frames observed and predicted, which horizons.

``martinez8`` and ``mao256`` draw their windows exactly as the published Human3.6M protocols
(Martinez et al. 2017; Mao et al. 2019): per action, a fresh
``numpy.random.RandomState(1234567890)`` draws alternately ``randint(16, T1 - 150)`` for
sub-action 1 and ``randint(16, T2 - 150)`` for sub-action 2 (T: 25 fps lengths); a draw ``i``
observes frames ``i .. i+49`` and predicts ``i+50 .. i+74``. ``thesis1000`` draws 1000 windows
per action uniformly over all of the action's test windows (50 + 50 frames, the thesis's test),
``all`` takes every window with a stride (AMASS style), at any frame rate: 2 s observed and 1 s
predicted (50 + 25 frames at 25 fps), each horizon read at the nearest predicted frame.

``cmu256`` is this project's CMU protocol (the Li et al. 2018 exponential-map files, packed at
25 fps): the draw of ``mao256`` carried over to CMU's test clips. Per action, one fresh
``numpy.random.RandomState(1234567890)`` makes 256 draws; draw n is from the action's n-th test
sequence in turn (sequences ordered by their number, then name; with two sequences this is
mao256's alternation), ``i = randint(0, T - 75)`` (T: that sequence's 25 fps length); the window
observes frames ``i .. i+49`` and predicts ``i+50 .. i+74``. The bound is Mao et al.'s CMU test
code's (``randint(0, T - 75)``, 50 + 25 frames), not SRNN's ``randint(16, T - 150)``: most CMU test
clips are shorter than the 167 frames that needs. Sequences with no window (T <= 75) are skipped
with a warning. Mao et al.'s own CMU test is not this: it draws 8 windows per test file with a
fresh generator per file, on every 2nd frame of the 120 Hz files labelled as 40 ms apart; with
one test file per action, cmu256's first 8 draws are those 8 at the same frame rate.

The stochastic protocols (``DiversityProtocol``: K sampled futures per window, scored by
``shapecast.evaluation.diversity``) share the one registry: ``get_protocol`` finds either kind by
name, ``register_protocol`` adds one.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

__all__ = [
    "SRNN_SEED",
    "SequenceRef",
    "Window",
    "Protocol",
    "DiversityProtocol",
    "PROTOCOLS",
    "register_protocol",
    "get_protocol",
    "srnn_draws",
    "cycled_draws",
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


def cycled_draws(lengths: list[int], count: int, window: int, seed: int = SRNN_SEED) -> list[tuple[int, int]]:
    """The ``cmu256`` draws: one ``RandomState(seed)``, ``count`` draws; draw n is from sequence
    ``k = n % len(lengths)``: ``randint(0, lengths[k] - window)``. Returns [(k, i), ...] in draw
    order; every length must exceed ``window``."""
    rng = np.random.RandomState(seed)
    draws = []
    for n in range(count):
        k = n % len(lengths)
        draws.append((k, int(rng.randint(0, lengths[k] - window))))
    return draws


def horizon_frames(horizon_ms: float, fps: float, nearest: bool = False) -> int:
    """A horizon in ms -> the number of predicted frames it covers (80 ms at 25 fps -> 2, i.e. the
    predicted frame of 0-based index 1). A horizon between two frames raises ValueError, or with
    ``nearest`` gives the nearest frame (at least 1: 80 ms at 30 fps -> 2, 66.7 ms)."""
    exact = horizon_ms * fps / 1000.0
    frames = round(exact)
    if nearest:
        if not exact > 0:
            raise ValueError(f"horizon {horizon_ms} ms must be > 0")
        return max(frames, 1)
    if frames < 1 or not math.isclose(frames, exact, abs_tol=1e-6):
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
    (None: any fps; the frame counts are then given at ``frames_fps``, see ``at_fps``), scored at
    ``horizons_ms``.

    kind: ``srnn`` (the seeded Human3.6M draws, ``rounds`` per action), ``cycled`` (``count``
    seeded draws per action over its sequences in turn, ``cycled_draws``), ``random`` (``count``
    uniform windows per action, ``seed``) or ``strided`` (every window, ``stride`` frames apart).
    mpjpe_joints: {skeleton name: joints MPJPE averages over}; skeletons not named: all joints.
    """

    stochastic: ClassVar[bool] = False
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
    frames_fps: float = 25.0
    mpjpe_joints: dict[str, tuple[int, ...]] = field(default_factory=dict, compare=False)
    description: str = field(default="", compare=False)

    @property
    def window_frames(self) -> int:
        return self.observed_frames + self.predicted_frames

    def at_fps(self, fps: float) -> Protocol:
        """The protocol as it runs on a store at ``fps``. A fixed-rate protocol is returned as it is
        (evaluation refuses another rate); an any-fps one keeps its durations: its observed and
        predicted frames scaled from ``frames_fps`` to ``fps`` (``all``: 50 + 25 at 25 fps ->
        60 + 30 at 30 fps). The stride stays in the store's frames."""
        if self.fps is not None or math.isclose(fps, self.frames_fps):
            return self
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        scale = fps / self.frames_fps
        return replace(
            self,
            observed_frames=max(1, round(self.observed_frames * scale)),
            predicted_frames=max(1, round(self.predicted_frames * scale)),
            frames_fps=float(fps),
        )

    def horizon_indices(self, fps: float) -> dict[float, int]:
        """{horizon_ms: 0-based predicted-frame index}; every horizon must lie in the predicted window.
        Any-fps protocols read a horizon between frames at the nearest frame."""
        out = {}
        for h in self.horizons_ms:
            n = horizon_frames(h, fps, nearest=self.fps is None)
            if n > self.predicted_frames:
                raise ValueError(
                    f"protocol {self.name}: horizon {h} ms needs {n} frames, it predicts {self.predicted_frames}"
                )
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
                warnings.warn(
                    f"{self.name}: skipping {label}: no sub-action {' or '.join(missing)} in the test set", stacklevel=3
                )
                continue
            s1, s2 = subs["1"], subs["2"]
            short = [s.name for s in (s1, s2) if s.num_frames - 150 <= 16]
            if short:
                warnings.warn(
                    f"{self.name}: skipping {label}: {', '.join(short)} shorter than 167 frames", stacklevel=3
                )
                continue
            for sub, i in srnn_draws(s1.num_frames, s2.num_frames, self.rounds, self.seed):
                # The draw i is the first observed frame when 50 are observed; other input
                # lengths end at the same frame, i + 49 (Mao: start i + 50 - input_n).
                wins.append(Window((s1 if sub == 1 else s2).name, i + 50 - self.observed_frames))
        return wins

    def _windows_cycled(self, action: str, group: list[SequenceRef]) -> list[Window]:
        order = sorted(group, key=lambda s: (int(s.subaction) if str(s.subaction).isdigit() else math.inf, s.name))
        usable = [s for s in order if s.num_frames > self.window_frames]
        short = [s.name for s in order if s.num_frames <= self.window_frames]
        if not usable:
            warnings.warn(
                f"{self.name}: skipping {action!r}: no sequence has more than {self.window_frames} frames", stacklevel=3
            )
            return []
        if short:
            warnings.warn(
                f"{self.name}: {action!r}: {', '.join(short)} left out, not more than {self.window_frames} frames",
                stacklevel=3,
            )
        draws = cycled_draws([s.num_frames for s in usable], self.count, self.window_frames, self.seed)
        return [Window(usable[k].name, i) for k, i in draws]

    def _windows_random(self, action: str, group: list[SequenceRef]) -> list[Window]:
        counts = np.array([max(s.num_frames - self.window_frames + 1, 0) for s in group])
        if counts.sum() == 0:
            warnings.warn(
                f"{self.name}: skipping {action!r}: no sequence has {self.window_frames} frames", stacklevel=3
            )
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
            warnings.warn(
                f"{self.name}: skipping {action!r}: no sequence has {self.window_frames} frames", stacklevel=3
            )
        return wins


@dataclass(frozen=True)
class DiversityProtocol:
    """A stochastic protocol (``shapecast.evaluation.diversity``). positions: the joint-position
    layout scored (its source layout is accepted too); fps: the store's rate; windows of
    ``observed_frames`` + ``predicted_frames`` every ``stride`` frames; ``samples`` futures each;
    ``multimodal_threshold_m``: the last-observed-pose distance of the multi-modal ground truth."""

    stochastic: ClassVar[bool] = True
    name: str
    positions: str
    fps: float = 50.0
    observed_frames: int = 25
    predicted_frames: int = 100
    stride: int = 25
    samples: int = 50
    multimodal_threshold_m: float = 0.5
    description: str = field(default="", compare=False)

    @property
    def window_frames(self) -> int:
        return self.observed_frames + self.predicted_frames


PROTOCOLS: dict[str, Protocol | DiversityProtocol] = {}
"""Every protocol by name, deterministic and stochastic (``register_protocol``)."""


def register_protocol(protocol: Protocol | DiversityProtocol) -> Protocol | DiversityProtocol:
    """Add ``protocol`` to the registry: ``get_protocol``, ``shapecast evaluate --protocol`` and the
    benchmark suite find it by name."""
    if protocol.name in PROTOCOLS and PROTOCOLS[protocol.name] is not protocol:
        raise ValueError(f"protocol name {protocol.name!r} already registered")
    PROTOCOLS[protocol.name] = protocol
    return protocol


for _protocol in (
    Protocol(
        "martinez8",
        "srnn",
        50,
        25,
        rounds=4,
        description="Human3.6M Euler protocol of Martinez et al. 2017: 8 seeded windows per action, 50 + 25 frames",
    ),
    Protocol(
        "mao256",
        "srnn",
        50,
        25,
        horizons_ms=(80, 160, 320, 400, 560, 720, 880, 1000),
        rounds=128,
        description="Human3.6M 3D protocol of Mao et al.: 256 seeded windows per action, 50 + 25 frames, MPJPE",
    ),
    Protocol(
        "thesis1000",
        "random",
        50,
        50,
        horizons_ms=(80, 160, 320, 400, 560, 1000, 2000),
        count=1000,
        description="the seed thesis's test: 1000 random windows per action, 50 + 50 frames",
    ),
    Protocol(
        "cmu256",
        "cycled",
        50,
        25,
        horizons_ms=(80, 160, 320, 400, 560, 720, 880, 1000),
        count=256,
        description="CMU (Li et al. 2018 files) 3D protocol of this project: 256 seeded windows per action, "
        "50 + 25 frames, MPJPE",
    ),
    Protocol(
        "all",
        "strided",
        50,
        25,
        fps=None,
        stride=5,
        mpjpe_joints={"smpl24": tuple(range(4, 22))},
        description="every window, stride 5 frames (AMASS style), 2 s observed + 1 s predicted "
        "(50 + 25 frames at 25 fps), any fps",
    ),
    DiversityProtocol(
        "diverse_h36m",
        "h36m_joints48",
        description="Human3.6M stochastic protocol (DLow and later): 16 joints, 50 Hz, 25 + 100 frames "
        "every 25th frame of S9, S11, K = 50",
    ),
    DiversityProtocol(
        "diverse_cmu",
        "cmu_joints48",
        stride=10,
        description="CMU variant of the stochastic protocol: the 16 matching joints, 50 Hz, 25 + 100 frames "
        "every 10th frame, K = 50",
    ),
):
    register_protocol(_protocol)


def get_protocol(name: str, stride: int | None = None, stochastic: bool | None = None) -> Protocol | DiversityProtocol:
    """A protocol by name; ``all`` takes an optional ``stride`` (also written ``all:10``).
    stochastic: True / False finds only the stochastic / deterministic ones, None either."""
    base, _, arg = name.partition(":")
    known = [n for n, p in PROTOCOLS.items() if stochastic is None or p.stochastic == stochastic]
    if base not in known:
        kind = "stochastic protocol" if stochastic else "protocol"
        raise ValueError(f"unknown {kind} {name!r}; available: {', '.join(known)}")
    proto = PROTOCOLS[base]
    if arg:
        stride = int(arg)
    if stride is not None:
        if proto.stochastic or proto.kind != "strided" or stride < 1:
            raise ValueError(f"a stride >= 1 applies to protocol 'all' only, got {name!r} with stride {stride}")
        proto = replace(proto, name=f"all:{stride}", stride=stride)
    return proto
