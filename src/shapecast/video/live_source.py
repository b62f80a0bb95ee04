"""Frames of a live source, as a camera delivers them: a video file played at its own frame rate,
a camera device (``/dev/videoN`` or ``N``), or a stream URL ffmpeg reads.

A reader thread decodes the source (ffmpeg through imageio-ffmpeg) and publishes each frame into a
bounded queue (``queue_size`` frames, default 1: the newest). A frame the consumer has not taken
when a newer one arrives is dropped and counted, so a slow consumer never makes the queue grow:
it sees the latest frame, late by at most its own processing time. A file (or a URL with a known
duration) is paced by its timestamps, frame i published at start + i / fps; a camera and a live
stream pace themselves.

``get(timeout_s)`` hands the next frame or None at the end; ``end_reason`` then says why: the
source ended, stalled (no frame for ``timeout_s``), or sent a frame that is not a whole picture.
"""

from __future__ import annotations

import collections
import subprocess
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapecast.errors import InputError
from shapecast.video.frames import read_header

__all__ = ["LiveFrame", "FrameSource", "open_source", "source_kind"]


@dataclass(frozen=True)
class LiveFrame:
    """index: the frame's number in the source (dropped frames count); t_s: its timestamp
    (index / fps); arrival_s: when the reader published it (``time.perf_counter``); image (H, W, 3) uint8 RGB."""

    index: int
    t_s: float
    arrival_s: float
    image: np.ndarray


def source_kind(source: str) -> str:
    """ "camera" (an integer or /dev/video*), "url" (scheme://...) or "file"."""
    if source.isdigit() or source.startswith("/dev/video"):
        return "camera"
    if "://" in source:
        return "url"
    return "file"


def _ffmpeg_input(source: str) -> tuple[str, list[str]]:
    """What ffmpeg is given for ``source``: (input, input options)."""
    kind = source_kind(source)
    if kind == "camera":
        return (f"/dev/video{source}" if source.isdigit() else source), ["-f", "v4l2"]
    return source, []


class _FfmpegFrames:
    """Raw RGB frames of an ffmpeg process; ``close()`` (from any thread) ends it, which also
    unblocks a read waiting on a stalled source."""

    def __init__(self, source: str, width: int, height: int):
        import imageio_ffmpeg

        path, options = _ffmpeg_input(source)
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-nostdin",
            "-loglevel",
            "error",
            *options,
            "-i",
            path,
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ]
        self.shape = (height, width, 3)
        self.source = source
        # Its own session: a Ctrl-C reaches shapecast, which ends the run cleanly, not the decoder.
        self._proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True
        )

    def __iter__(self) -> Iterator[np.ndarray]:
        size = int(np.prod(self.shape))
        stdout = self._proc.stdout
        while True:
            raw = stdout.read(size)
            if not raw:
                return
            if len(raw) != size:
                raise InputError(f"frame is not a whole picture ({len(raw)} of {size} bytes)", self.source)
            yield np.frombuffer(raw, np.uint8).reshape(self.shape)

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
        self._proc.stdout.close()


class FrameSource:
    """frames: the source's (H, W, 3) uint8 frames (any iterable, read on the reader thread); fps:
    its frame rate; realtime: publish frame i at start + i / fps (a file played as a camera);
    queue_size: frames kept for the consumer (older ones are dropped); on_close: called by
    ``close()`` from the consumer's thread to stop the decoder (so that a stalled read returns)."""

    def __init__(
        self,
        frames: Iterable[np.ndarray],
        width: int,
        height: int,
        fps: float,
        realtime: bool,
        queue_size: int = 1,
        name: str = "",
        on_close: Callable[[], None] | None = None,
    ):
        if queue_size < 1:
            raise InputError(f"queue size must be >= 1, got {queue_size}")
        self.width, self.height, self.fps, self.realtime, self.name = width, height, float(fps), realtime, name
        self._frames = frames
        self._on_close = on_close
        self._queue: collections.deque[LiveFrame] = collections.deque(maxlen=queue_size)
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.read = 0  # frames the reader published
        self.dropped = 0  # published frames the consumer never took
        self.end_reason = ""
        self._ended = False
        self._thread = threading.Thread(target=self._run, name="shapecast-live-reader", daemon=True)

    def __enter__(self) -> FrameSource:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _finish(self, reason: str) -> None:
        with self._cond:
            if not self._ended:
                self._ended, self.end_reason = True, reason
            self._cond.notify_all()

    def _run(self) -> None:
        start = time.perf_counter()
        shape = (self.height, self.width, 3)
        try:
            for index, image in enumerate(self._frames):
                if self._stop.is_set():
                    return
                if self.realtime:
                    wait = start + index / self.fps - time.perf_counter()
                    if wait > 0 and self._stop.wait(wait):
                        return
                image = np.asarray(image)
                if image.shape != shape or image.dtype != np.uint8:
                    self._finish(
                        f"frame {index} is corrupt ({image.dtype} {tuple(image.shape)}, expected uint8 {shape})"
                    )
                    return
                frame = LiveFrame(index, index / self.fps, time.perf_counter(), image)
                with self._cond:
                    if len(self._queue) == self._queue.maxlen:
                        self.dropped += 1  # the oldest, never taken, falls out
                    self._queue.append(frame)
                    self.read += 1
                    self._cond.notify_all()
            self._finish(f"source ended after {self.read} frames")
        except InputError as e:
            self._finish(f"frame {self.read} is corrupt ({e.problem})")
        except (OSError, RuntimeError, ValueError) as e:
            self._finish(
                f"frame {self.read} could not be read "
                f"({str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__})"
            )

    def get(self, timeout_s: float) -> LiveFrame | None:
        """The oldest frame not yet taken (the newest, with queue_size 1), waiting up to ``timeout_s``;
        None when the source has ended (``end_reason`` says why), stalled for ``timeout_s`` or
        was closed."""
        deadline = time.perf_counter() + timeout_s
        with self._cond:
            while not self._queue:
                if self._ended or self._stop.is_set():  # closed: a consumer thread waiting here returns at once
                    return None
                left = deadline - time.perf_counter()
                if left <= 0:
                    self._ended, self.end_reason = (
                        True,
                        f"source stalled: no frame for {timeout_s:g} s after {self.read} frames",
                    )
                    return None
                self._cond.wait(left)
            return self._queue.popleft()

    def close(self) -> None:
        """Stop the reader (and the decoder under it); frames still queued count as dropped."""
        self._stop.set()
        if self._on_close is not None:
            self._on_close()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        with self._cond:
            self.dropped += len(self._queue)
            self._queue.clear()
            self._cond.notify_all()


def _probe(source: str) -> tuple[int, int, float, float]:
    """(width, height, fps, duration_s) of ``source`` from ffmpeg's stream header."""
    import imageio_ffmpeg

    path, options = _ffmpeg_input(source)
    reader, width, height, fps, duration = read_header(
        lambda: imageio_ffmpeg.read_frames(path, input_params=options), "video source", "source", source
    )
    reader.close()
    return width, height, fps, duration if np.isfinite(duration) else 0.0


def open_source(source: str | Path, queue_size: int = 1, realtime: bool | None = None) -> FrameSource:
    """A ``FrameSource`` for a video file, a camera (``/dev/videoN`` or ``N``) or a URL. ``realtime``
    None: pace files and URLs with a duration (not cameras or live streams)."""
    source = str(source)
    kind = source_kind(source)
    if kind == "file" and not Path(source).is_file():
        raise InputError("file not found", source)
    width, height, fps, duration = _probe(source)
    if realtime is None:
        realtime = kind == "file" or (kind == "url" and duration > 0)
    frames = _FfmpegFrames(source, width, height)
    return FrameSource(frames, width, height, fps, realtime, queue_size, source, on_close=frames.close)
