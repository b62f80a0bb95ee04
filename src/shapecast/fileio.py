"""Atomic writes: every output goes to a temporary file in the same folder, then is renamed.
Reads that turn a damaged file into an ``InputError``: ``read_yaml``, ``read_npz``."""

from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from shapecast.errors import InputError


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` only if the block succeeds.

    ``suffix`` defaults to the target's own suffix, so writers that pick a format from the file
    name (imageio, numpy, h5py) see the right one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".tmp-{path.name}.", suffix=suffix if suffix is not None else path.suffix, dir=path.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the file the permissions a plain open() would have.
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def save_figure(fig, path: str | Path, dpi: float | str = "figure") -> Path:
    """Write a matplotlib figure to ``path`` as PNG through ``atomic_path``, then close it (so
    long jobs that plot repeatedly do not keep figures alive)."""
    import matplotlib.pyplot as plt

    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    return Path(path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def read_yaml(path: str | Path, what: str = "YAML file") -> Any:
    """Parse a YAML file; a missing, binary or malformed file raises InputError naming ``what``."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} not found", path)
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0] if str(e) else e.__class__.__name__
        raise InputError(f"{what} is not valid YAML ({first})", path) from None
    except UnicodeDecodeError:
        raise InputError(f"{what} is not a text file", path) from None


# What numpy and zipfile raise for a damaged .npz: a bad zip directory (BadZipFile), corrupt deflate
# data (zlib.error), a flipped compression method (NotImplementedError), a bad array header
# (ValueError, KeyError), a wrong CRC (BadZipFile), a cut file (EOFError, OSError); an encrypted
# entry (RuntimeError) or a header that asks for an impossibly large array (MemoryError).
_NPZ_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    OSError,
    ValueError,
    KeyError,
    NotImplementedError,
    RuntimeError,
    MemoryError,
)


def read_npz(path: str | Path, keys: Iterable[str] | None = None, what: str = "npz") -> dict[str, np.ndarray]:
    """The arrays of ``keys`` that the .npz at ``path`` holds (every array if None), read at once.

    A truncated or corrupt file, or one holding Python objects, raises InputError naming ``what``."""
    wanted = None if keys is None else set(keys)
    try:
        with open(path, "rb") as fh:  # ours to close: np.load leaks its own handle when the zip is bad
            if fh.read(4) not in (b"PK\x03\x04", b"PK\x05\x06"):  # else np.load tries .npy, then pickle
                raise ValueError("not an .npz (zip) archive")
            fh.seek(0)
            with np.load(fh, allow_pickle=False) as z:
                return {k: z[k] for k in z.files if wanted is None or k in wanted}
    except _NPZ_ERRORS as e:
        msg = str(e).splitlines()[0][:100] if str(e) else type(e).__name__
        if "allow_pickle" in msg or "Object arrays" in msg:
            msg = "holds Python objects, not plain arrays"
        elif isinstance(e, zlib.error):
            msg = f"corrupt compressed data ({msg})"
        elif isinstance(e, OSError) and e.strerror:
            msg = e.strerror
        raise InputError(f"unreadable {what}: {msg}", path) from None
