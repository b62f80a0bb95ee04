"""torch's intra-op thread count for a block of small-tensor work."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

__all__ = ["torch_threads"]


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch's intra-op threads set to ``n`` inside (process-wide), restored after. Work on small
    tensors (a fit's steps, a rendered frame's ops) gains no wall time from a second thread, which
    doubles the CPU time and, on a busy machine, makes small ops several times slower while its
    spin-waits wait for a core."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)
