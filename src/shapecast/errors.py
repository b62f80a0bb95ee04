"""One error type for bad input: the CLI prints it as one line and exits with code 2."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input: names the file (if any) and the problem.

    The CLI catches it and prints ``path: problem`` with exit code 2, without a traceback.
    """

    def __init__(self, problem: str, path: str | Path | None = None):
        self.problem = problem
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {problem}" if self.path else problem)
