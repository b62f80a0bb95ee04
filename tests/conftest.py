"""Shared test helpers."""

import pytest

from shapecast.cli.main import main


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
