"""Shared test helpers."""

import hashlib
import importlib.util
import os
import tempfile
from pathlib import Path

import pytest


def _numba_cache_dir() -> str:
    """A numba cache of the package's current kernel sources: numba keys a cached function on its own
    file only, so a kernel calling an edited one elsewhere would run its old code from an older cache;
    here any edit to a file with kernels starts a fresh cache, and the tests never see a stale one."""
    package = Path(importlib.util.find_spec("shapecast").submodule_search_locations[0])
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" in text:
            digest.update(path.relative_to(package).as_posix().encode() + text)
    return str(Path(tempfile.gettempdir()) / f"shapecast-test-numba-{digest.hexdigest()[:16]}")


os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()  # before numba is imported

from shapecast.cli.main import main  # noqa: E402


@pytest.fixture
def run_cli(capsys):
    """Run the ``shapecast`` entry point in-process: run_cli([...]) -> (exit code, stdout + stderr)."""

    def run(args: list[str]) -> tuple[int, str]:
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as e:
            code = e.code or 0
        captured = capsys.readouterr()
        return code, captured.out + captured.err

    return run
