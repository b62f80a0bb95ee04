"""The ``shapecast`` command. Each module in this package that defines ``register(app)`` adds its
commands, so a feature's CLI lives next to nothing but itself."""

from __future__ import annotations

import importlib
import pkgutil
import sys

import typer
from rich.console import Console

from shapecast.errors import InputError

app = typer.Typer(
    name="shapecast",
    help="Forecast human motion with body shape.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
_err = Console(stderr=True)


def _register_commands() -> None:
    import shapecast.cli as pkg

    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if info.name == "main":
            continue
        module = importlib.import_module(f"shapecast.cli.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(app)


_register_commands()


def main(argv: list[str] | None = None) -> None:
    try:
        app(args=argv, prog_name="shapecast")
    except InputError as e:
        _err.print(f"[bold red]error:[/] {e}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except FileNotFoundError as e:
        _err.print(f"[bold red]error:[/] {e.filename or e}: file not found", highlight=False, soft_wrap=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
