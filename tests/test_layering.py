"""Data flow one way (docs/architecture.md, "Layers"): each package imports only packages of its
own layer or below; `inference` never imports `report`, and `report` imports no CLI module."""

import ast
import pathlib

import jaxcilia

PACKAGE = pathlib.Path(jaxcilia.__file__).resolve().parent


def _imports(path: pathlib.Path):
    """(module imported, enclosing function's qualified name or None) for every import in `path`,
    relative imports resolved against the module's package."""
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    found = []

    def visit(node, scope):
        for child in ast.iter_child_nodes(node):
            inner = scope
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = f"{scope}.{child.name}" if scope else child.name
            if isinstance(child, ast.Import):
                found.extend((a.name, scope) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    parts = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(parts + ([child.module] if child.module else []))
                found.extend([(base, scope)] + [(f"{base}.{a.name}", scope) for a in child.names])
            visit(child, inner)

    visit(ast.parse(path.read_text(), str(path)), None)
    return found


def _cli(path: pathlib.Path) -> bool:
    """The CLI modules (`*_cli.py`, `jaxcilia/cli`), which may import every stage."""
    return path.name.endswith("_cli.py") or path.name == "cli.py" or "cli" in path.relative_to(PACKAGE).parts[:-1]


def _violations(package: str, forbidden) -> list[str]:
    """'file: scope imports module' for each import of a non-CLI module of `package` that
    `forbidden(path, module, scope)` rejects."""
    return [f"{path.name}: {scope or 'module level'} imports {module}"
            for path in sorted((PACKAGE / package).rglob("*.py")) if not _cli(path)
            for module, scope in _imports(path) if forbidden(path, module, scope)]


def _is_report(module: str) -> bool:
    return module == "jaxcilia.report" or module.startswith("jaxcilia.report.")


def test_inference_never_imports_report():
    assert _violations("inference", lambda path, m, scope: _is_report(m)) == []


def test_report_imports_no_cli_module():
    def cli(path, module, scope):
        last = module.rsplit(".", 1)[-1]
        return module == "jaxcilia.cli" or module.startswith("jaxcilia.cli.") or last.endswith("_cli") or last == "typer"

    assert _violations("report", cli) == []


LAYERS = (
    ("_x64", "_cache", "_typing", "_defaults", "errors", "units", "sharding", "_io", "_plausible", "_validate", "_progress", "_lsq",
     "params", "data"),
    ("models",),
    ("traces", "dpd"),
    ("analysis",),
    ("solvers", "cgmodel"),
    ("lammps",),
    ("inference",),
    ("report",),
    ("pipeline",),
    ("cli", "__main__", "__init__"),
)
"""The layers, bottom first, of every top-level module and package of jaxcilia."""


def test_every_package_imports_only_its_layer_or_below():
    rank = {name: i for i, layer in enumerate(LAYERS) for name in layer}
    units = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in PACKAGE.rglob("*.py")}
    assert units - set(rank) == set(), f"modules without a layer: {sorted(units - set(rank))}"
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        here = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
        for module, scope in _imports(path):
            if module.startswith("jaxcilia."):
                there = module.split(".")[1]
                if there in rank and rank[there] > rank[here]:
                    upward.append(f"{path.relative_to(PACKAGE)}: {scope or 'module level'} imports {module}")
    assert upward == []
