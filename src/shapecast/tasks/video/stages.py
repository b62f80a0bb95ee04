"""The pipeline's stages: one rich progress bar per stage (or silent), and the wall time of each."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

__all__ = ["Stages", "timed"]


class Stages:
    """One rich progress bar per stage (or silent), with wall times and the process's CPU time
    (all threads) in each: the cost of a stage whatever else the machine runs."""

    def __init__(self, progress):
        self.progress = progress
        self.timings: dict[str, float] = {}
        self.cpu_s: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str, total: int | None):
        task = self.progress.add_task(name, total=total) if self.progress is not None else None
        start, start_cpu = time.perf_counter(), time.process_time()
        done = [0]

        def advance(n: int = 1):
            done[0] += n
            if task is not None:
                self.progress.advance(task, n)

        try:
            yield advance
        finally:
            self.timings[name] = time.perf_counter() - start
            self.cpu_s[name] = time.process_time() - start_cpu
            if task is not None:  # the container's frame count is an estimate: end the bar full
                final = max(done[0], 1)
                self.progress.update(task, total=final, completed=final)

    def move(self, source: str, target: str, seconds: float) -> None:
        """Attribute ``seconds`` measured inside stage ``source`` to stage ``target``."""
        self.timings[source] -= seconds
        self.timings[target] = self.timings.get(target, 0.0) + seconds


def timed(frames: Iterator[np.ndarray]) -> tuple[Iterator[np.ndarray], list[float]]:
    """Wrap an iterator; the returned list's one item accumulates the seconds spent inside it."""
    spent = [0.0]

    def gen():
        while True:
            start = time.perf_counter()
            try:
                item = next(frames)
            except StopIteration:
                return
            finally:
                spent[0] += time.perf_counter() - start
            yield item

    return gen(), spent
