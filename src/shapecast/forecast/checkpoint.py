"""Checkpoints are data, not code: a dict of tensors and plain Python values, written atomically,
read with ``torch.load(weights_only=True)`` so a file from anywhere cannot run code on load, after
a check of its zip records' CRCs (which torch.load skips) so a damaged file is refused, not loaded
as wrong weights.

Written by the trainer, read by ``Predictor`` and by the trainer's resume: the format lives here,
in the layer above both. Layout (format "shapecast-checkpoint", version 1):
  model: {name, config (dict), state (state_dict)}; optimizer, scheduler: state dicts; step;
  best_metric; rng: {torch, cuda, numpy, python} (``training.rng``); train_config: the fully resolved config (dict);
  stats: {mean, std} (D,) normalisation of the store; representation, fps, actions (names of the
  one-hot), loss_dims_ignored (columns left out of the loss), package_version.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path
from typing import Any

import torch

from shapecast._version import __version__
from shapecast.errors import InputError
from shapecast.fileio import atomic_path

__all__ = ["FORMAT", "VERSION", "save_checkpoint", "load_checkpoint"]

FORMAT = "shapecast-checkpoint"
VERSION = 1
_REQUIRED = ("model", "step", "stats", "representation", "fps", "train_config")


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (plus format and version) to ``path`` atomically."""
    payload = {"format": FORMAT, "version": VERSION, "package_version": __version__, **payload}
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint safely; anything that is not a complete shapecast checkpoint -> InputError."""
    path = Path(path)
    if not path.is_file():
        raise InputError("checkpoint not found", path)
    damaged = _damaged_record(path)
    if damaged is not None:
        raise InputError(f"damaged checkpoint ({damaged} fails its check)", path)
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises UnpicklingError, RuntimeError, EOFError, ... for bad files
        # Every weights_only failure mentions weights_only; only a refused class is an "Unsupported global".
        reason = (
            "it holds objects other than tensors and plain values"
            if "Unsupported global" in str(e)
            else "truncated or not a torch file"
        )
        raise InputError(f"not a shapecast checkpoint ({reason})", path) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError("not a shapecast checkpoint (no 'format: shapecast-checkpoint')", path)
    if payload.get("version") != VERSION:
        raise InputError(
            f"unsupported checkpoint version {payload.get('version')!r} (this shapecast reads {VERSION})", path
        )
    missing = [k for k in _REQUIRED if k not in payload]
    if missing:
        raise InputError(f"checkpoint lacks {', '.join(missing)}", path)
    return payload


def _damaged_record(path: Path) -> str | None:
    """The first record of a zip-format torch file whose bytes fail their CRC (torch.load does not
    check them: flipped bytes in a tensor would load as wrong weights), named without the archive's
    folder; None if all pass or the file is no zip (torch.load then judges it)."""
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError):
        return None
    try:
        with z:
            bad = z.testzip()
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, NotImplementedError) as e:
        return f"a record ({type(e).__name__})"
    return None if bad is None else f"record {bad.split('/', 1)[-1]}"
