"""The house rules of DESIGN.md that code review alone does not keep, checked on the source text.

Imports are read with ``ast`` from every module of ``assembly_sim/``, ``model/`` and ``envs/``,
those inside functions (lazy imports) included, relative ones resolved. Only imports under
``if TYPE_CHECKING:`` are left out: they never run.

- no import cycle between modules;
- no cycle between package folders (``assembly_sim/datasets`` <-> ``assembly_sim/manual``);
  ``assembly_sim/cli.py``, the composition root, is exempt;
- ``assembly_sim`` imports ``model`` or ``envs`` only in its CLI;
- no source file over 500 lines.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import cache
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("assembly_sim", "model", "envs")
COMPOSITION_ROOT = "assembly_sim.cli"
MAX_LINES = 500


@dataclass(frozen=True)
class Site:
    """Where one module imports another: the importing file and line."""

    path: Path
    line: int

    def __str__(self) -> str:
        return f"{self.path.relative_to(REPO)}:{self.line}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def source_files() -> dict[str, Path]:
    """Module name -> file, for every module of the three packages."""
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


def _deepest_module(dotted: str, modules: dict[str, Path]) -> str | None:
    """The longest prefix of ``dotted`` that is one of our modules (None: a third-party import)."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        name = ".".join(parts[:k])
        if name in modules:
            return name
    return None


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skipped: set[int] = set()
    for node in ast.walk(tree):
        test = getattr(node, "test", None)
        if isinstance(node, ast.If) and (
            (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
        ):
            skipped.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return skipped


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> dict[str, Site]:
    """The modules (ours only) that module ``name`` imports anywhere in its file, with a site each."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    skipped = _type_checking_nodes(tree)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: dict[str, Site] = {}

    def add(target: str | None, node: ast.stmt) -> None:
        if target is not None and target != name and target not in found:
            found[target] = Site(path, node.lineno)

    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(_deepest_module(alias.name, modules), node)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            for alias in node.names:
                # ``from pkg import sub`` imports the submodule when there is one.
                full = f"{origin}.{alias.name}"
                add(full if full in modules else _deepest_module(origin, modules), node)
    return found


@cache
def import_graph() -> dict[str, dict[str, Site]]:
    """Module -> {imported module -> first import site}."""
    modules = source_files()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def find_cycle(graph: dict[str, dict[str, Site]]) -> list[str] | None:
    """One cycle ``[a, b, ..., a]`` of ``graph``, or None (iterative DFS, deterministic order)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    for start in sorted(graph):
        if state.get(start):
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt) and nxt in graph:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph[nxt])))
    return None


def _describe(cycle: list[str], graph: dict[str, dict[str, Site]]) -> str:
    steps = [f"{a} -> {b} ({graph[a][b]})" for a, b in zip(cycle, cycle[1:], strict=False)]
    return "import cycle: " + "; ".join(steps)


def folder_of(module: str) -> str:
    """The package folder a module belongs to, as a path relative to the repository.

    A folder is a subpackage directory (``assembly_sim/datasets``, ``assembly_sim/datasets/procedural``)
    or a top-level package (``model``, ``envs``). The loose modules at the top of ``assembly_sim``
    (the data model, pose maths, errors, atomic writes, the demo) are each their own unit: they are
    the foundation every folder builds on, not one concern.
    """
    path = source_files()[module].relative_to(REPO)
    top = path.parts[0]
    if top != "assembly_sim":
        return top
    if len(path.parts) == 2 and path.name != "__init__.py":
        return path.as_posix()
    return path.parent.as_posix()


def folder_graph() -> dict[str, dict[str, Site]]:
    """Folder -> {imported folder -> first import site}, the composition root left out."""
    graph: dict[str, dict[str, Site]] = {}
    for module, targets in import_graph().items():
        if module == COMPOSITION_ROOT:
            continue
        src = folder_of(module)
        graph.setdefault(src, {})
        for target, site in targets.items():
            dst = folder_of(target)
            if dst != src:
                graph[src].setdefault(dst, site)
    return graph


# ----------------------------------------------------------------------------------- the rules


def test_the_graph_sees_lazy_and_relative_imports(tmp_path):
    """The parser itself: a lazy import inside a function and a relative import are both edges."""
    pkg = REPO / "assembly_sim"
    modules = {"assembly_sim.a": pkg / "a.py", "assembly_sim.b": pkg / "b.py", "assembly_sim.sub.c": pkg}
    src = tmp_path / "a.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from assembly_sim import b\n"
        "def f():\n    from .sub import c\n"
    )
    found = imports_of("assembly_sim.a", src, modules)
    assert set(found) == {"assembly_sim.sub.c"}  # the TYPE_CHECKING import is left out
    assert find_cycle({"x": {"y": found["assembly_sim.sub.c"]}, "y": {"x": found["assembly_sim.sub.c"]}}) == [
        "x", "y", "x",
    ]
    assert find_cycle({"x": {"y": found["assembly_sim.sub.c"]}, "y": {}}) is None


def test_the_graph_covers_every_package():
    graph = import_graph()
    assert {m.split(".")[0] for m in graph} == set(PACKAGES)
    # Known edges, one lazy: the CLI imports the network only inside its commands.
    assert "assembly_sim.datasets.folder" in graph["assembly_sim.datasets.opener"]
    assert "model.predict" in graph[COMPOSITION_ROOT]


def test_no_import_cycle_between_modules():
    graph = import_graph()
    cycle = find_cycle(graph)
    assert cycle is None, _describe(cycle, graph)


def test_no_import_cycle_between_package_folders():
    graph = folder_graph()
    cycle = find_cycle(graph)
    assert cycle is None, "folder " + _describe(cycle, graph)


def test_assembly_sim_imports_model_and_envs_only_in_its_cli():
    offending = [
        f"{module} imports {target} ({site})"
        for module, targets in sorted(import_graph().items())
        if module.split(".")[0] == "assembly_sim" and module != COMPOSITION_ROOT
        for target, site in targets.items()
        if target.split(".")[0] in ("model", "envs")
    ]
    assert not offending, "; ".join(offending)


def test_no_source_file_over_500_lines():
    long = {
        str(path.relative_to(REPO)): n
        for path in source_files().values()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, f"over {MAX_LINES} lines: " + ", ".join(f"{p} ({n})" for p, n in sorted(long.items()))
