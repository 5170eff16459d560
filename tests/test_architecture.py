"""The layer contract of docs/architecture.md, checked on the source with ``ast``.

Bottom to top: core -> kinematics -> metrology -> models -> reports -> workflows ->
studies -> batch -> cli.  A package imports only packages below it (and itself);
models never imports metrology; core uses only the standard library, numpy and scipy;
the domain packages (core .. reports) and the batch runner name no CLI option in the
messages they raise.
Every import counts, also those inside functions.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

LAYERS: tuple[str, ...] = ("core", "kinematics", "metrology", "models", "reports", "workflows", "studies",
                           "batch", "cli")
RANK = {name: rank for rank, name in enumerate(LAYERS)}
FORBIDDEN = {("models", "metrology")}  # below in the order, but models holds models, not file readers
CORE_THIRD_PARTY = {"numpy", "scipy"}
# the domain packages and the batch runner; the CLI (or a workflow acting for it) adds option names
NO_FLAG_PACKAGES = ("core", "kinematics", "metrology", "models", "reports", "batch")

_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _package_files() -> list[Path]:
    return sorted(p for name in LAYERS if (REPO / name).is_dir() for p in (REPO / name).rglob("*.py"))


def _module_parts(path: Path) -> list[str]:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def _layer_of(module: str) -> str:
    """The layer a dotted module name belongs to: ``metro.kinematics._fk`` -> ``kinematics``."""
    parts = module.split(".")
    return parts[1] if parts[0] == "metro" and len(parts) > 1 else parts[0]


def _imported_roots(path: Path, tree: ast.AST) -> list[tuple[int, str]]:
    """(line, top-level name) of every import in the file, relative imports resolved."""
    found = []
    package = _module_parts(path) if path.name == "__init__.py" else _module_parts(path)[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, _layer_of(alias.name)) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0 and node.module == "metro":  # from metro import kinematics, ...
                found.extend((node.lineno, alias.name) for alias in node.names)
            elif node.level == 0:
                found.append((node.lineno, _layer_of(node.module or "")))
            elif node.level > len(package):
                found.append((node.lineno, "<beyond the package root>"))
            else:
                base = package[: len(package) - node.level + 1]
                found.append((node.lineno, base[0]))
    return found


def _layer_violations() -> list[str]:
    out = []
    for path in _package_files():
        rel = path.relative_to(REPO).as_posix()
        own = rel.split("/")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
        for line, root in _imported_roots(path, tree):
            if root == own:
                continue
            if root in RANK:
                if RANK[root] > RANK[own]:
                    out.append(f"{rel}:{line}: {own} imports {root}, a layer above it")
                elif (own, root) in FORBIDDEN:
                    out.append(f"{rel}:{line}: {own} must not import {root}")
            elif root.startswith("<"):
                out.append(f"{rel}:{line}: relative import {root}")
            elif own == "core" and root not in CORE_THIRD_PARTY and root not in sys.stdlib_module_names:
                out.append(f"{rel}:{line}: core imports {root} (only the standard library, numpy, scipy)")
    return out


def _message_strings(node: ast.Raise) -> list[str]:
    return [c.value for c in ast.walk(node) if isinstance(c, ast.Constant) and isinstance(c.value, str)]


def _flag_violations() -> list[str]:
    out = []
    for name in NO_FLAG_PACKAGES:
        for path in sorted((REPO / name).rglob("*.py")) if (REPO / name).is_dir() else []:
            rel = path.relative_to(REPO).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
            for node in ast.walk(tree):
                if isinstance(node, ast.Raise) and node.exc is not None:
                    flags = sorted({m for s in _message_strings(node) for m in _FLAG.findall(s)})
                    if flags:
                        out.append(f"{rel}:{node.lineno}: message names {', '.join(flags)}")
    return out


def _check(violations: list[str]) -> None:
    """Fail, listing every violation as ``file:line: what``."""
    assert not violations, "\n".join(violations)


def test_the_checks_see_every_package():
    found = {path.relative_to(REPO).parts[0] for path in _package_files()}
    assert {"core", "kinematics", "metrology", "models", "reports", "workflows", "batch", "cli"} <= found
    sample = REPO / "models" / "_evaluate.py"
    roots = {root for _, root in _imported_roots(sample, ast.parse(sample.read_text(encoding="utf-8")))}
    assert {"core", "numpy", "models"} <= roots  # absolute and relative imports both resolved


def test_each_package_imports_only_layers_below_it():
    _check(_layer_violations())


def test_library_messages_name_no_cli_option():
    _check(_flag_violations())


def test_cli_command_modules_do_not_import_each_other():
    # what two commands share lives in a private cli/_*.py module (issue #21)
    cli = Path(__file__).resolve().parent.parent / "cli"
    commands = {p.stem for p in cli.glob("*.py") if not p.stem.startswith("_")}
    offences = []
    for path in sorted(cli.glob("*.py")):
        if path.stem.startswith("_"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                module = (node.module or "").split(".")[-1] if node.level or (node.module or "").startswith(
                    "metro.cli.") else ""
                if module in commands and module != path.stem:
                    offences.append(f"cli/{path.name}:{node.lineno}: imports cli/{module}.py")
    assert offences == []
