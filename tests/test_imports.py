"""The package's import graph has no cycle, and ``import phaselabel`` stays light.

The graph is read from the source with :mod:`ast`, not by importing: every ``import`` and
``from … import`` anywhere in a module (at module level and inside functions and methods, where
"lazy" imports hide cycles), plus ``importlib.import_module`` with a string the module spells out.
Imports under ``if TYPE_CHECKING:`` never run, so their edges are kept apart: they are reported
but a cycle that needs one of them does not fail the test.

Edges follow what the interpreter executes:

* ``import a.b.c`` and ``from a.b.c import name`` depend on ``a.b.c`` (for a package, its
  ``__init__.py``); ``from a.b import c`` depends on the submodule ``a.b.c`` when there is one;
* importing ``a.b.c`` also runs the ``__init__.py`` of every package above it that is not a package
  above the importing module too (those are already initialised when the importing module runs), so
  ``phaselabel.evaluate.compare`` importing ``phaselabel.export.phases`` depends on ``phaselabel.export``;
* relative imports are resolved against the importing module's package.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import phaselabel

SRC = Path(phaselabel.__file__).resolve().parent


@dataclass(frozen=True, order=True)
class Edge:
    """One import of ``target`` by ``source``, at ``path:line``.

    Attributes:
        source: the importing module.
        target: the module it depends on.
        path: the importing file.
        line: line of the import statement.
        text: the statement as written (first line).
        type_checking: the import is under ``if TYPE_CHECKING:`` (never runs).
        lazy: the import is inside a function or method.
        via: the imported name when ``target`` is a package ``__init__`` run on the way to it.
    """

    source: str
    target: str
    path: str
    line: int
    text: str
    type_checking: bool = False
    lazy: bool = False
    via: str | None = None

    def describe(self) -> str:
        tags = [t for t, on in (("lazy", self.lazy), ("TYPE_CHECKING", self.type_checking)) if on]
        if self.via is not None:
            tags.append(f"runs {self.target}/__init__ on the way to {self.via}")
        suffix = f"  [{', '.join(tags)}]" if tags else ""
        return f"{self.source} -> {self.target}: {self.path}:{self.line}: {self.text}{suffix}"


def module_files(root: Path, package: str) -> dict[str, Path]:
    """Every module of the package at ``root`` (a folder holding ``__init__.py``), by dotted name."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join([package, *parts])] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _strings(node: ast.expr | None) -> list[str] | None:
    """The strings of a string constant or a tuple/list/set of them, else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        values = [_strings(e) for e in node.elts]
        if all(v is not None and len(v) == 1 for v in values):
            return [v[0] for v in values if v is not None]
    return None


def _string_names(tree: ast.Module) -> dict[str, list[str]]:
    """Names bound to string constants (or collections of them): module-level assignments, then loop targets."""
    names: dict[str, list[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            value = _strings(node.value)
            if value is not None:
                names[node.targets[0].id] = value
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            value = _strings(node.value)
            if value is not None:
                names[node.target.id] = value
    for loop in ast.walk(tree):
        if isinstance(loop, ast.For) and isinstance(loop.target, ast.Name):
            it = loop.iter
            value = names.get(it.id) if isinstance(it, ast.Name) else _strings(it)
            if value is not None:
                names.setdefault(loop.target.id, value)
    return names


def _imports(tree: ast.Module) -> Iterator[tuple[ast.AST, bool, bool]]:
    """Every import node with whether it is under ``if TYPE_CHECKING:`` and whether it is inside a function."""

    def visit(node: ast.AST, type_checking: bool, lazy: bool) -> Iterator[tuple[ast.AST, bool, bool]]:
        if isinstance(node, (ast.Import, ast.ImportFrom, ast.Call)):
            yield node, type_checking, lazy
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.body:
                yield from visit(child, True, lazy)
            for child in node.orelse:
                yield from visit(child, type_checking, lazy)
            return
        inner = lazy or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for sub in ast.iter_child_nodes(node):
            yield from visit(sub, type_checking, inner)

    yield from visit(tree, False, False)


def _is_import_module(call: ast.Call) -> bool:
    f = call.func
    return (isinstance(f, ast.Attribute) and f.attr == "import_module") or (
        isinstance(f, ast.Name) and f.id == "import_module"
    )


def _resolve_relative(module: str, is_package: bool, level: int, name: str | None) -> str:
    parts = module.split(".")
    base = parts if is_package else parts[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, name] if name else base)


def _targets(
    node: ast.AST, module: str, is_package: bool, modules: Mapping[str, Path], strings: Mapping[str, list[str]]
) -> list[str]:
    """The dotted names a node imports (each to be mapped onto the package's modules)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            base = _resolve_relative(module, is_package, node.level, node.module)
        out = []
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            out.append(sub if sub in modules else base)
        return out
    if isinstance(node, ast.Call) and _is_import_module(node) and node.args:
        arg = node.args[0]
        if isinstance(arg, ast.Name):
            return list(strings.get(arg.id, []))
        return _strings(arg) or []
    return []


def import_edges(root: Path, package: str) -> list[Edge]:
    """Every import edge between the modules of the package at ``root`` (self-imports left out)."""
    modules = module_files(root, package)
    edges: set[Edge] = set()
    for module, path in modules.items():
        source = path.read_text(encoding="utf-8")
        lines = source.splitlines()
        tree = ast.parse(source, filename=str(path))
        is_package = path.name == "__init__.py"
        strings = _string_names(tree)
        rel = path.relative_to(root.parent).as_posix()
        own_packages = {".".join(module.split(".")[:k]) for k in range(1, module.count(".") + 1 + is_package)}
        for node, type_checking, lazy in _imports(tree):
            lineno = getattr(node, "lineno", 0)
            text = lines[lineno - 1].strip() if lineno else ""
            for name in _targets(node, module, is_package, modules, strings):
                if name != package and not name.startswith(package + "."):
                    continue
                parts = name.split(".")
                # the deepest module of the package the name reaches (a name inside a module maps to the module)
                target = next(".".join(parts[:k]) for k in range(len(parts), 0, -1) if ".".join(parts[:k]) in modules)
                hits: list[tuple[str, str | None]] = [(target, None)]
                # __init__ of every package on the way that the importing module is not already inside
                for k in range(1, target.count(".") + 1):
                    pkg = ".".join(parts[:k])
                    if pkg not in own_packages:
                        hits.append((pkg, target))
                for tgt, via in hits:
                    if tgt != module:
                        edges.add(Edge(module, tgt, rel, lineno, text, type_checking, lazy, via))
    return sorted(edges)


def strongly_connected(nodes: Iterable[str], edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan's algorithm, iterative), each sorted."""
    graph: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in edges:
        graph.setdefault(a, []).append(b)
        graph.setdefault(b, [])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work: list[tuple[str, Iterator[str]]] = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return sorted(out)


def import_cycles(root: Path, package: str) -> tuple[list[list[str]], list[list[str]], list[Edge]]:
    """Cycles of the runtime imports, cycles that need a ``TYPE_CHECKING`` import, and all edges."""
    edges = import_edges(root, package)
    nodes = module_files(root, package)
    runtime = strongly_connected(nodes, [(e.source, e.target) for e in edges if not e.type_checking])
    every = strongly_connected(nodes, [(e.source, e.target) for e in edges])
    return runtime, [c for c in every if c not in runtime], edges


def format_cycles(cycles: list[list[str]], edges: list[Edge], *, runtime_only: bool) -> str:
    """Each cycle's modules and the import lines inside it."""
    out = []
    for members in cycles:
        inside = set(members)
        out.append(f"cycle of {len(members)} modules: {', '.join(members)}")
        for e in edges:
            if e.source in inside and e.target in inside and not (runtime_only and e.type_checking):
                out.append("    " + e.describe())
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------- the package
def test_the_package_has_no_import_cycle() -> None:
    runtime, typing_only, edges = import_cycles(SRC, "phaselabel")
    assert len(module_files(SRC, "phaselabel")) > 50 and len(edges) > 200  # the graph was really read
    if typing_only:  # reported (pytest -rP), not a failure: these imports never run
        print("cycles that need a TYPE_CHECKING import (not failing):")
        print(format_cycles(typing_only, edges, runtime_only=False))
    assert not runtime, f"{len(runtime)} import cycle(s) in src/phaselabel:\n" + format_cycles(
        runtime, edges, runtime_only=True
    )


# ---------------------------------------------------------------------------------------------- the graph builder
def _write_package(root: Path, files: Mapping[str, str]) -> Path:
    pkg = root / "toy"
    for name, text in files.items():
        path = pkg / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return pkg


def test_the_graph_builder_finds_lazy_relative_and_package_cycles(tmp_path: Path) -> None:
    pkg = _write_package(
        tmp_path,
        {
            "__init__.py": "",
            "a.py": "from toy import b\n",
            "b.py": "def f():\n    from .a import thing\n    return thing\n",
            "c.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from toy.d import D\n",
            "d.py": "import toy.c\n",
            "e.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import os\nelse:\n    import toy.f\n",
            "f.py": "import importlib\nNAMES = ('toy.i',)\nfor n in NAMES:\n    importlib.import_module(n)\n",
            "i.py": "from toy.e import x\n",
            "sub/__init__.py": "from . import inner\n",
            "sub/helper.py": "",
            "sub/inner.py": "import toy.g\nfrom toy.sub import helper\n",
            "g.py": "from toy.sub.inner import y\nimport os\n",
            "h.py": "from toy.sub import inner\n",
        },
    )
    runtime, typing_only, edges = import_cycles(pkg, "toy")
    assert runtime == [["toy.a", "toy.b"], ["toy.e", "toy.f", "toy.i"], ["toy.g", "toy.sub", "toy.sub.inner"]]
    assert typing_only == [["toy.c", "toy.d"]]
    by_pair = {(e.source, e.target): e for e in edges}
    assert by_pair[("toy.b", "toy.a")].lazy and by_pair[("toy.b", "toy.a")].line == 2
    assert by_pair[("toy.c", "toy.d")].type_checking and not by_pair[("toy.e", "toy.f")].type_checking
    assert not by_pair[("toy.f", "toy.i")].lazy and by_pair[("toy.f", "toy.i")].text == "importlib.import_module(n)"
    # g reaches toy.sub.inner through toy/sub/__init__.py; the package's own modules do not re-run it
    assert by_pair[("toy.g", "toy.sub")].via == "toy.sub.inner"
    assert ("toy.sub.inner", "toy.sub.helper") in by_pair and ("toy.sub.inner", "toy.sub") not in by_pair
    assert ("toy.h", "toy.sub.inner") in by_pair and ("toy.h", "toy.sub") in by_pair
    text = format_cycles(runtime, edges, runtime_only=True)
    assert "toy.b -> toy.a: toy/b.py:2: from .a import thing  [lazy]" in text
    assert "cycle of 3 modules: toy.e, toy.f, toy.i" in text


def test_strongly_connected_components() -> None:
    edges = [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d"), ("d", "e"), ("e", "d"), ("f", "f")]
    assert strongly_connected("abcdefg", edges) == [["a", "b", "c"], ["d", "e"]]
    assert strongly_connected("xyz", [("x", "y"), ("y", "z")]) == []


# ---------------------------------------------------------------------------------------------- import cost
def test_importing_the_package_loads_no_heavy_or_optional_dependency() -> None:
    heavy = ("matplotlib", "av", "openai", "starlette", "ray", "pandas", "rerun")
    code = f"import sys, phaselabel\nprint(','.join(sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r})))\n"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert done.stdout.strip() == ""
