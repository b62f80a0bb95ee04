"""The layer order of docs/architecture.md holds: every import of every module (module-level and
inside functions, and module names given as strings) goes to its own layer or one above it."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "shapecast"
DOC = ROOT / "docs" / "architecture.md"

# (importing module, imported module) pairs allowed against the order, each with its reason in
# docs/architecture.md.
EXCEPTIONS: set[tuple[str, str]] = set()

_MODULE_NAME = re.compile(r"shapecast(\.[A-Za-z_][A-Za-z0-9_]*)+")


def layer_order() -> dict[str, int]:
    """{top-level name of src/shapecast (folder or module file stem): row of the doc's layer table}."""
    text = DOC.read_text()
    table = text[text.index("| folder |") : text.index("## Conventions")]
    order: dict[str, int] = {}
    for row in [line for line in table.splitlines() if line.startswith("| `")]:
        first_cell = row.split("|")[1]
        for name in re.findall(r"`([^`]+)`", first_cell):
            order[name.rstrip("/").removesuffix(".py")] = len({*order.values()})
    return order


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path) -> list[tuple[str, int]]:
    """[(absolute module name, line)] of every import and module-name string constant in ``path``."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            # ``from shapecast.x import y`` may name a submodule y: count both.
            out += [(module, node.lineno)] + [(f"{module}.{a.name}", node.lineno) for a in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and _MODULE_NAME.fullmatch(node.value):
            out.append((node.value, node.lineno))
    return [(m, line) for m, line in out if m == "shapecast" or m.startswith("shapecast.")]


def layer_of(module: str) -> str:
    """``shapecast.data.store`` -> ``data``; the package itself -> ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_top_level_name_has_a_layer():
    order = layer_order()
    names = {p.stem for p in PACKAGE.iterdir() if (p.suffix == ".py" or (p / "__init__.py").is_file())}
    assert names - set(order) == set(), "add these to the layer table of docs/architecture.md"


def test_imports_follow_the_layer_order():
    order = layer_order()
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        source = module_name(path)
        for target, line in imported_modules(path):
            src, dst = layer_of(source), layer_of(target)
            if dst not in order or (source, target) in EXCEPTIONS:
                continue  # a name inside the package (``from shapecast import __version__``)
            if order[dst] > order[src]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {src} imports {target} ({dst} is below {src})")
    assert not bad, "imports against docs/architecture.md:\n" + "\n".join(bad)


def test_exceptions_are_still_needed():
    edges = {(module_name(p), t) for p in PACKAGE.rglob("*.py") for t, _ in imported_modules(p)}
    assert EXCEPTIONS <= edges, f"no longer imported, drop from EXCEPTIONS: {EXCEPTIONS - edges}"


def _loaded_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sys.modules))"
    return set(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split())


def test_light_imports_stay_light():
    # Building or loading a model needs no HDF5; evaluation needs no renderer; a Predictor no trainer.
    assert "h5py" not in _loaded_after("import shapecast.models")
    assert "shapecast.rendering" not in _loaded_after("import shapecast.evaluation")
    assert "shapecast.training.trainer" not in _loaded_after("import shapecast.forecast.predictor")
