"""The package's import graph: ``common/`` stands below the algorithms, and no modules import each other.

Read from the source (every ``import`` statement, also those under ``TYPE_CHECKING`` or inside a function),
so that a circle hidden from the interpreter by a deferred import still fails here.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_rmaddpg"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def imported(name: str) -> set[str]:
    """The package's modules that module ``name`` imports (``from a import b`` counts ``a.b`` where that
    is a module, else ``a``)."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    [*package.split(".")[: len(package.split(".")) - node.level + 1], base]
                ).strip(".")
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base)
    return {module for module in found if module in MODULES and module != name}


GRAPH = {name: imported(name) for name in MODULES}


def test_common_imports_only_common():
    """The shared layer knows no algorithm, env or zoo: they build on it, never the other way round."""
    outside = {
        name: sorted(module for module in targets if not module.startswith("sb3_rmaddpg.common"))
        for name, targets in GRAPH.items()
        if name.startswith("sb3_rmaddpg.common")
    }
    assert {name: targets for name, targets in outside.items() if targets} == {}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as the modules along it (first repeated last), or None."""
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> list[str] | None:
        if node in path:
            return [*path[path.index(node) :], node]
        if node in done:
            return None
        for target in sorted(graph[node]):
            cycle = visit(target, [*path, node])
            if cycle:
                return cycle
        done.add(node)
        return None

    for start in sorted(graph):
        cycle = visit(start, [])
        if cycle:
            return cycle
    return None


def test_no_import_cycle():
    """Modules other than the package roots (whose ``__init__`` gathers the public names) form no cycle."""
    roots = {name for name, path in MODULES.items() if path.name == "__init__.py"}
    graph = {name: targets - roots for name, targets in GRAPH.items() if name not in roots}
    assert find_cycle(graph) is None


def test_cycle_finder_finds_the_circle_save_util_had():
    """The check can fail: buffer files that imported the algorithm (for a type hint) closed a circle."""
    graph = {name: set(targets) for name, targets in GRAPH.items()}
    graph["sb3_rmaddpg.common.save_util"].add("sb3_rmaddpg.common.off_policy")
    cycle = find_cycle(graph)
    assert cycle is not None and {"sb3_rmaddpg.common.save_util", "sb3_rmaddpg.common.off_policy"} <= set(
        cycle
    )
