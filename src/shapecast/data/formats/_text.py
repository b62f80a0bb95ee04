"""Reading comma-separated float tables (the exponential-map text formats) with checked shapes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapecast.errors import InputError


def first_line_width(path: str | Path) -> int | None:
    """Number of comma-separated numbers on the first line, or None if it is not such a line."""
    try:
        with open(path, "rb") as fh:
            line = fh.readline(1 << 16)
    except OSError:
        return None
    try:
        values = [float(v) for v in line.decode("ascii").strip().split(",")]
    except (UnicodeDecodeError, ValueError):
        return None
    return len(values)


def read_float_table(path: str | Path, width: int) -> np.ndarray:
    """(T, width) float64 from a text file with ``width`` comma-separated numbers per line.

    A short last line (truncated file), a line of another width, text, NaN/Inf or a number beyond
    float32 -> InputError naming the line.
    """
    path = Path(path)
    try:
        data = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    except ValueError as e:
        raise InputError(f"not a table of {width} comma-separated numbers per line ({_short(e)})", path) from None
    except UnicodeDecodeError:
        raise InputError("not a text file", path) from None
    if data.shape[0] == 0:
        raise InputError("file has no frames", path)
    if data.shape[1] != width:
        raise InputError(f"expected {width} values per line, found {data.shape[1]}", path)
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        raise InputError(f"NaN or Inf on line {int(np.flatnonzero(bad)[0]) + 1}", path)
    huge = (np.abs(data) > np.finfo(np.float32).max).any(axis=1)  # motion is kept as float32
    if huge.any():
        raise InputError(f"number beyond the float32 range on line {int(np.flatnonzero(huge)[0]) + 1}", path)
    return data


def _short(e: Exception) -> str:
    # numpy appends advice about its own API after a ";" ("use `usecols` ..."): not for our users.
    return str(e).splitlines()[0].split(";")[0][:120]
