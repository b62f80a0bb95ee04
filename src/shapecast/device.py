"""Where a model runs: the device by name (``--device``, ``run.device``), for a forecast and for training."""

from __future__ import annotations

import torch

from shapecast.errors import InputError

__all__ = ["select_device"]


def select_device(name: str = "auto", local_rank: int = 0) -> torch.device:
    """auto: cuda (this rank's GPU) if present, else mps, else cpu."""
    if name != "auto":
        try:
            device = torch.device(name)
        except RuntimeError:
            raise InputError(f"unknown device {name!r} (auto, cpu, cuda, cuda:N, mps)") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise InputError(f"device {name!r}: this machine has no CUDA GPU (use cpu or auto)")
        if device.type == "mps" and not _mps_available():
            raise InputError(f"device {name!r}: MPS is not available here (use cpu or auto)")
        return device
    if torch.cuda.is_available():
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    if _mps_available():
        return torch.device("mps")
    return torch.device("cpu")


def _mps_available() -> bool:
    return getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available()
