"""The package's import graph: no loops, and every import goes down the layers.

The graph is read from the source (``ast``), counting imports inside functions; imports
under ``if TYPE_CHECKING:`` are left out (they never run: annotations only). An import of
``drive.x.y`` also runs ``drive/x/__init__.py``, which is the package's own business and is
not counted as an edge.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import drive

PACKAGE = Path(drive.__file__).resolve().parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("drive.errors", "drive.io", "drive.numeric", "drive.parts", "drive.deckguard"),
    ("drive.dea",),
    ("drive.scene",),
    ("drive.circuit",),
    ("drive.engine",),
    ("drive.provenance",),
    ("drive.analysis",),
    ("drive.levels",),
    ("drive.simulation",),
    ("drive.studies",),
    ("drive.golden",),
    ("drive.report",),
    ("drive.cli",),
    ("drive",),
)
"""The layers, from the bottom: a module may import from its own layer (with no loop) and
from those below, never from those above. A name stands for the module and everything
under it, except ``drive``, the facade, which stands for itself only."""


def module_names() -> dict[str, Path]:
    """Every module of the package by dotted name."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("drive", *path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = module_names()


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(node: ast.AST, in_function: bool = False) -> Iterator[tuple[ast.AST, bool]]:
    """Every import statement under ``node`` that runs, with whether it is in a function."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _type_checking(child):
            else_branch = ast.Module(body=child.orelse, type_ignores=[])
            yield from _imports(else_branch, in_function)  # the else branch runs
            continue
        if isinstance(child, ast.Import | ast.ImportFrom):
            yield child, in_function
        inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
        yield from _imports(child, inner)


def _resolve(name: str) -> str | None:
    """The package module that ``import name`` loads last (None outside the package)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def edges() -> dict[str, dict[str, bool]]:
    """module → {imported module: True when any import of it is inside a function}."""
    out: dict[str, dict[str, bool]] = {}
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        here = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: dict[str, bool] = {}
        for node, in_function in _imports(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = here.split(".")[: len(here.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                for alias in node.names:  # a submodule, or a name of the module
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in MODULES else base)
            for target in targets:
                module = _resolve(target) if target.startswith("drive") else None
                if module is None or module == name:
                    continue
                if module != "drive" and name.startswith(module + "."):
                    continue  # outside, itself, or its own parent package (not the facade)
                found[module] = found.get(module, False) or in_function
        out[name] = found
    return out


def layer_of(module: str) -> int:
    """The index of the layer that holds ``module`` (the longest matching name)."""
    best, index = "", -1
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            inside = module == prefix or (prefix != "drive" and module.startswith(prefix + "."))
            if inside and len(prefix) > len(best):
                best, index = prefix, i
    return index


def cycles(graph: dict[str, dict[str, bool]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


GRAPH = edges()


def test_every_module_has_a_layer() -> None:
    assert [m for m in MODULES if layer_of(m) < 0] == []


def test_the_graph_is_read() -> None:
    """The reader sees imports that are there (a reader that saw none would pass the rest)."""
    assert "drive.scene.model" in GRAPH["drive.simulation"]
    assert "drive.levels.reduced" in GRAPH["drive.simulation"]
    assert sum(len(v) for v in GRAPH.values()) > 150


def test_no_import_loops() -> None:
    assert cycles(GRAPH) == []


def test_imports_go_down_the_layers() -> None:
    upward = [
        f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})"
        for a, targets in GRAPH.items()
        for b in targets
        if layer_of(b) > layer_of(a)
    ]
    assert upward == []


def test_a_loop_and_an_upward_import_are_caught() -> None:
    graph = {"a": {"b": False}, "b": {"c": False}, "c": {"a": True}, "d": {}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert layer_of("drive.report.run") > layer_of("drive.simulation") > layer_of("drive.scene")
    assert layer_of("drive.newmodule") == -1  # a module nobody placed has no layer
    assert layer_of("drive") == len(LAYERS) - 1


def test_imports_that_run_are_read_and_type_checking_ones_are_not() -> None:
    tree = ast.parse(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import drive.simulation\nelse:\n    import drive.engine\n"
        "class C:\n    import drive.io\n"
        "def f():\n    from drive import parts\n"
    )
    found = {
        (n.names[0].name if isinstance(n, ast.Import) else n.module, f) for n, f in _imports(tree)
    }
    assert ("drive.engine", False) in found and ("drive.io", False) in found
    assert ("drive", True) in found
    assert not any(name == "drive.simulation" for name, _ in found)


def _says_why(lines: list[str], lineno: int) -> bool:
    """The import at ``lineno`` (from 1) carries ``# heavy:`` or ``# lazy:`` on its line, or
    a comment line with one stands right above the block of imports it belongs to (blank
    lines inside the block allowed)."""
    marks = ("# heavy:", "# lazy:")
    k = lineno - 1
    if any(m in lines[k] for m in marks):
        return True
    while k > 0:
        k -= 1
        text = lines[k].strip()
        if not text:  # isort's blank line between third-party and package imports
            continue
        if text.startswith("#"):
            return any(m in text for m in marks)
        if not text.startswith(("import ", "from ")):
            return False
    return False


def test_a_reason_above_a_block_of_imports_covers_it() -> None:
    lines = ["def f():", "    # heavy: matplotlib", "    import a", "    import b", "    x = 1"]
    assert _says_why(lines, 3) and _says_why(lines, 4)
    assert not _says_why(["def f():", "    import a"], 2)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_inside_functions_say_why(module: str) -> None:
    """An import inside a function is for a heavy dependency loaded on first use, and says
    so: ``# heavy: ...`` on its line or on a comment line above its block of imports
    (``# lazy: ...`` for the facade's own loading)."""
    path = MODULES[module]
    lines = path.read_text().splitlines()
    silent = [
        f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {lines[node.lineno - 1].strip()}"
        for node, in_function in _imports(ast.parse(path.read_text()))
        if in_function and not _says_why(lines, node.lineno)
    ]
    assert silent == []
