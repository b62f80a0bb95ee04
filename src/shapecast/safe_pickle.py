"""One restricted unpickler for pickles made by other programs: the video estimators' result files
(VIBE, PARE, PHALP, WHAM: ``shapecast.data.formats.video_estimates``) and SMPL model files
(``shapecast.body.smpl``).

A pickle is a program: ``pickle.load`` on a file from the internet can run any callable it names.
``safe_loads`` admits only what such files are made of: numpy arrays and scalars, and plain
containers (dict, list, tuple, set, str, bytes, numbers, None), plus the names a caller admits with
``allow`` (e.g. stand-ins for another tool's classes). Anything else (a function, a class, a module
attribute) is refused before it is looked up, with an ``InputError``.

It also reads joblib dumps (what those tools write with ``joblib.dump``) without importing joblib:
joblib replaces each array by a ``NumpyArrayWrapper`` record and writes the raw array bytes right
after it in the stream (after a one-byte padding length and that many padding bytes, since joblib
0.12 aligned arrays to 16 bytes); the whole stream may be zlib, gzip, bz2, xz or lzma compressed.
Object arrays (whose bytes are a nested pickle) are refused. Python 2 pickles (the official SMPL
files) are read with their byte strings as latin-1, as numpy's arrays in them need.
"""

from __future__ import annotations

import _compat_pickle
import bz2
import gzip
import io
import lzma
import pickle
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from shapecast.errors import InputError

# (module, name) -> the object the unpickler may hand out; nothing else resolves.
_ALLOWED: dict[tuple[str, str], object] = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("builtins", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("builtins", "complex"): complex,
    ("builtins", "bytearray"): bytearray,
    ("collections", "OrderedDict"): dict,
}
# numpy moved its pickling helpers from numpy.core to numpy._core in 2.0; files carry either name.
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED[(_mod, "_reconstruct")] = np._core.multiarray._reconstruct
    _ALLOWED[(_mod, "scalar")] = np._core.multiarray.scalar
for _mod in ("numpy.core.numeric", "numpy._core.numeric"):
    _ALLOWED[(_mod, "_frombuffer")] = np._core.numeric._frombuffer
# dtype classes (numpy >= 1.25 pickles dtypes through them, e.g. numpy.dtypes.Float64DType).
for _name in dir(np.dtypes):
    if _name.endswith("DType"):
        _ALLOWED[("numpy.dtypes", _name)] = getattr(np.dtypes, _name)


def _latin1_encode(text: str, encoding: str = "latin1") -> bytes:
    # Protocol-2 pickles store bytes as _codecs.encode(text, "latin1"); admit exactly that codec.
    if encoding not in ("latin1", "latin-1"):
        raise pickle.UnpicklingError(f"refusing _codecs.encode with encoding {encoding!r}")
    return text.encode("latin1")


_ALLOWED[("_codecs", "encode")] = _latin1_encode


class _JoblibArray:
    """Stand-in for joblib's NumpyArrayWrapper: only its recorded attributes, never its methods."""

    def __setstate__(self, state):
        if not isinstance(state, dict):
            raise pickle.UnpicklingError("malformed joblib array record")
        self.__dict__.update(state)


_ALLOWED[("joblib.numpy_pickle", "NumpyArrayWrapper")] = _JoblibArray

_MAGIC = (
    (b"\x1f\x8b", gzip.decompress),
    (b"BZ", bz2.decompress),
    (b"\xfd7zXZ", lzma.decompress),
    (b"\x5d\x00", lzma.decompress),
    (b"\x78", zlib.decompress),
)


Allow = Callable[[str, str], object]
"""(module, name) -> the object a caller admits for that global, or None to refuse it."""


class _RestrictedUnpickler(pickle._Unpickler):
    # The pure-Python unpickler, because the C one does not let BUILD be extended (joblib arrays).
    dispatch = dict(pickle._Unpickler.dispatch)

    def __init__(self, fh: io.BufferedIOBase, allow: Allow | None = None):
        super().__init__(fh, encoding="latin1")
        self._fh = fh
        self._allow = allow

    def find_class(self, module: str, name: str):
        if self.proto < 3:  # Python 2 era names (__builtin__.set, copy_reg._reconstructor, ...)
            module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
            module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        found = _ALLOWED.get((module, name))
        if found is None and self._allow is not None:
            found = self._allow(module, name)
        if found is None:
            raise pickle.UnpicklingError(
                f"refusing to load {module}.{name}: only numpy arrays and plain containers are allowed"
            )
        return found

    def _load_build(self):
        pickle._Unpickler.load_build(self)
        if isinstance(self.stack[-1], _JoblibArray):
            self.stack[-1] = self._read_joblib_array(self.stack[-1])

    dispatch[pickle.BUILD[0]] = _load_build

    def _read_joblib_array(self, record: _JoblibArray) -> np.ndarray:
        dtype = getattr(record, "dtype", None)
        shape = getattr(record, "shape", None)
        order = getattr(record, "order", "C")
        if not isinstance(dtype, np.dtype) or not isinstance(shape, tuple) or order not in ("C", "F"):
            raise pickle.UnpicklingError("malformed joblib array record")
        if dtype.hasobject:
            raise pickle.UnpicklingError("refusing a joblib object array (its items are a nested pickle)")
        if getattr(record, "numpy_array_alignment_bytes", None) is not None:
            pad = self._fh.read(1)
            if len(pad) != 1:
                raise pickle.UnpicklingError("file ends inside a joblib array")
            self._fh.read(pad[0])
        count = int(np.prod(shape, dtype=np.int64))
        data = self._fh.read(count * dtype.itemsize)
        if len(data) != count * dtype.itemsize:
            raise pickle.UnpicklingError("file ends inside a joblib array")
        flat = np.frombuffer(data, dtype=dtype, count=count).copy()
        return flat.reshape(shape[::-1]).T if order == "F" else flat.reshape(shape)


def safe_loads(data: bytes, source: str | Path | None = None, allow: Allow | None = None):
    """Unpickle ``data`` (plain pickle or joblib dump, maybe compressed) admitting only safe types
    and what ``allow`` admits; anything else, or bytes that are no pickle, raises InputError."""
    for magic, decompress in _MAGIC:
        if data.startswith(magic):
            try:
                data = decompress(data)
            except Exception as e:
                raise InputError(f"cannot decompress ({e})", source) from None
            break
    try:
        return _RestrictedUnpickler(io.BytesIO(data), allow).load()
    except pickle.UnpicklingError as e:
        raise InputError(f"unsafe or malformed pickle: {e}", source) from None
    except Exception as e:  # truncated or foreign bytes surface as many error types
        raise InputError(f"not a readable pickle ({type(e).__name__}: {e})", source) from None


def safe_load_pickle(path: str | Path, allow: Allow | None = None):
    """Read a pickle / joblib file from ``path`` with the restricted unpickler (``allow`` as in ``safe_loads``)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror})", path) from None
    return safe_loads(data, path, allow)
