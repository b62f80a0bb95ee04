"""A live source's frames with their landmarks, for ``shapecast live``: ``DetectAhead`` finds the
next frame's on a thread of its own while the consumer works on this one; ``InOrder`` each frame's
when asked. Both give ``next()`` -> (frame, direct, mirrored, detect seconds) or None at the
source's end, and ``close()``."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

import numpy as np

from shapecast.video.landmarks import Landmarks
from shapecast.video.live_source import FrameSource, LiveFrame

__all__ = ["Detector", "DetectAhead", "InOrder"]

# frame (H, W, 3) uint8 -> (direct, mirrored) one-frame Landmarks (``FrameDetector.detect``)
Detector = Callable[[np.ndarray], tuple[Landmarks, Landmarks | None]]


class DetectAhead:
    """Landmarks found one frame ahead on a thread of their own: while the consumer fits, forecasts
    and draws frame n, the thread takes the source's newest frame and runs the detector on it.
    Queues of one each way: the thread takes a frame only once the consumer has taken the previous
    result, so a detection never waits behind another and none is made for nothing. Just in time:
    when the consumer's work on a frame takes longer than a detection, the thread waits out the
    difference (running averages of both) before taking the frame, so the frame is as fresh as
    when detected in turn and its result does not sit waiting. ``next()`` -> (frame, direct,
    mirrored, detect seconds) or None at the source's end; the thread's errors (a KeyboardInterrupt
    too) are raised there. ``close()`` stops and joins the thread."""

    SMOOTHING = 0.8  # weight of the past in the running averages

    def __init__(self, src: FrameSource, detector: Detector, timeout_s: float):
        self._src, self._detector, self._timeout_s = src, detector, timeout_s
        self._results: queue.Queue = queue.Queue(maxsize=1)
        self._wanted = threading.Semaphore(1)  # released when the consumer takes a result
        self._stop = threading.Event()
        self._detect_s = self._consume_s = 0.0  # running averages: one detection, the consumer's work on a frame
        self._taken_at: float | None = None
        self._thread = threading.Thread(target=self._run, name="shapecast-live-detector", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            self._wanted.acquire()
            if self._stop.is_set() or self._stop.wait(max(0.0, self._consume_s - self._detect_s)):
                return
            try:
                frame = self._src.get(self._timeout_s)
                if frame is None:
                    self._results.put(None)
                    return
                t0 = time.perf_counter()
                direct, mirrored = self._detector(frame.image)
                detect_s = time.perf_counter() - t0
                self._detect_s = (
                    detect_s
                    if not self._detect_s
                    else self.SMOOTHING * self._detect_s + (1 - self.SMOOTHING) * detect_s
                )
                self._results.put((frame, direct, mirrored, detect_s))
            except BaseException as e:  # noqa: BLE001 - raised again in the consumer's thread
                self._results.put(e)
                return

    def next(self) -> tuple[LiveFrame, Landmarks, Landmarks | None, float] | None:
        if self._taken_at is not None:  # the consumer's work on the frame it took last
            consume_s = time.perf_counter() - self._taken_at
            self._consume_s = (
                consume_s
                if not self._consume_s
                else self.SMOOTHING * self._consume_s + (1 - self.SMOOTHING) * consume_s
            )
        item = self._results.get()
        if isinstance(item, BaseException):
            raise item
        if item is not None:
            self._taken_at = time.perf_counter()
            self._wanted.release()  # the next frame's detection runs while this one is processed
        return item

    def close(self) -> None:
        self._stop.set()
        self._wanted.release()
        self._src.close()  # a wait for the next frame returns at once
        self._thread.join()


class InOrder:
    """The same interface without a thread: each frame detected when the consumer asks for it."""

    def __init__(self, src: FrameSource, detector: Detector, timeout_s: float):
        self._src, self._detector, self._timeout_s = src, detector, timeout_s

    def next(self) -> tuple[LiveFrame, Landmarks, Landmarks | None, float] | None:
        frame = self._src.get(self._timeout_s)
        if frame is None:
            return None
        t0 = time.perf_counter()
        direct, mirrored = self._detector(frame.image)
        return frame, direct, mirrored, time.perf_counter() - t0

    def close(self) -> None:
        pass
