"""Data flow one way: `inference` never imports `report` (except inside the three deprecated
`Fit` forwarders, which import it when called), and `report` imports no CLI module."""

import ast
import pathlib

import jaxcilia

PACKAGE = pathlib.Path(jaxcilia.__file__).resolve().parent
FORWARDERS = {("result.py", "Fit.save"), ("result.py", "Fit.report"), ("result.py", "Fit.load")}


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


def test_inference_never_imports_report():
    bad = []
    for path in sorted((PACKAGE / "inference").rglob("*.py")):
        if _cli(path):
            continue
        for module, scope in _imports(path):
            if (module == "jaxcilia.report" or module.startswith("jaxcilia.report.")) and (path.name, scope) not in FORWARDERS:
                bad.append(f"{path.name}: {scope or 'module level'} imports {module}")
    assert bad == []


def test_the_forwarders_are_where_the_rule_expects_them():
    """The exemption above names real functions that really import `report` (and only those)."""
    seen = {(p.name, s) for p in (PACKAGE / "inference").glob("*.py") for m, s in _imports(p)
            if m.startswith("jaxcilia.report") and not _cli(p)}
    assert seen == FORWARDERS


def test_report_imports_no_cli_module():
    bad = []
    for path in sorted((PACKAGE / "report").rglob("*.py")):
        if _cli(path):
            continue
        for module, scope in _imports(path):
            last = module.rsplit(".", 1)[-1]
            if module == "jaxcilia.cli" or module.startswith("jaxcilia.cli.") or last.endswith("_cli") or last == "typer":
                bad.append(f"{path.name}: {scope or 'module level'} imports {module}")
    assert bad == []
