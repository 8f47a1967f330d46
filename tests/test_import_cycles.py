"""No import cycle in swim: neither between its files nor between its top-level parts (docs/architecture.md).

Imports are read with :mod:`ast` from every file under ``src/swim``, function-local ones included (an import inside
a function is a dependency all the same; moving it there only hides a cycle). Left out: imports under
``if TYPE_CHECKING:`` (annotations only: they never run, so a task and the world it judges may name each other's
types), and the implicit import of a package's ``__init__`` that importing one of its modules brings.

* files: an edge ``a -> b`` for each import of module ``b`` in ``a`` (``from p import m`` is an import of ``p.m``
  when ``m`` is a module, else of ``p``);
* parts: the same edges between the top-level names under ``swim`` (``swim.sim``, ``swim.eval``, ``swim.config``).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def modules(src: Path = SRC) -> dict[str, Path]:
    """Dotted module name -> file, for every module and package of swim."""
    out = {}
    for path in sorted((src / "swim").rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _type_only(tree: ast.Module) -> set[int]:
    """ids of the nodes inside ``if TYPE_CHECKING:`` blocks."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    return skip


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Module -> the swim modules it imports (module-level and function-local, type-only imports left out)."""
    mods = modules(src)

    def owner(name: str) -> str:  # the longest module prefix of a dotted name
        while name not in mods:
            name = name.rpartition(".")[0]
        return name

    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        skip, deps = _type_only(tree), set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                deps.update(owner(a.name) for a in node.names if a.name.split(".")[0] == "swim")
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
                if base.split(".")[0] != "swim":
                    continue
                deps.update(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else owner(base) for a in node.names)
        deps.discard(name)
        graph[name] = deps
    return graph


def part_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module graph collapsed onto swim's top-level parts (``swim.a.b`` -> ``swim.a``)."""
    def part(m: str) -> str:
        return ".".join(m.split(".")[:2])

    out: dict[str, set[str]] = {}
    for m, deps in graph.items():
        out.setdefault(part(m), set()).update(part(d) for d in deps if part(d) != part(m))
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted: empty iff acyclic."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_cycle_between_files():
    assert cycles(import_graph()) == []


def test_no_cycle_between_parts():
    assert cycles(part_graph(import_graph())) == []


def test_the_checker_sees_function_local_and_relative_imports(tmp_path):
    pkg = tmp_path / "swim"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("")
    (pkg / "a" / "x.py").write_text("from . import y\n")
    (pkg / "a" / "y.py").write_text("def f():\n    from swim.b import z\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from swim.a import x\n"
                              "def g():\n    import swim.a.x\n")
    graph = import_graph(tmp_path)
    assert graph["swim.a.x"] == {"swim.a.y"} and graph["swim.a.y"] == {"swim.b"} and graph["swim.b"] == {"swim.a.x"}
    assert cycles(graph) == [["swim.a.x", "swim.a.y", "swim.b"]]
    assert cycles(part_graph(graph)) == [["swim.a", "swim.b"]]
