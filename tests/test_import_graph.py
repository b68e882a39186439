"""No import circles in the package: the graph of module -> imported module, over every import
statement of jaxsim/, envs/ and campaigns/ (module level and inside functions alike: a deferred
import only hides a circle until the function runs), must have no strongly connected component
of more than one module.

Edges: `import a.b` -> a.b; `from a import x` -> a.x where that is a module, else -> a (relative
imports resolved against the importing module's package). Imports under `if TYPE_CHECKING:`
are left out (they never run). Only modules of these packages count; a module importing itself
(a package's __init__ naming one of its own attributes) is no circle."""

from __future__ import annotations

import ast
from collections import defaultdict, deque
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("jaxsim", "envs", "campaigns")


def module_files() -> dict[str, Path]:
    """{dotted module name: file} of every .py under PACKAGES."""
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import / ImportFrom node that can run (not under `if TYPE_CHECKING:`)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
            continue
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def from_base(node: ast.ImportFrom, package: str) -> str:
    """The module a `from ... import` names, relative imports resolved against `package`."""
    if not node.level:
        return node.module or ""
    parts = package.split(".")
    return ".".join(parts[:len(parts) - (node.level - 1)] + ([node.module] if node.module else []))


def import_edges(modules: dict[str, Path]) -> dict[str, dict[str, list[int]]]:
    """{importer: {imported: [line, ...]}} between modules of `modules`."""
    edges: dict[str, dict[str, list[int]]] = defaultdict(lambda: defaultdict(list))  # lines in order of the walk
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _imports(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = from_base(node, package)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in modules else base)
            for target in targets:
                if target in modules and target != name and node.lineno not in edges[name][target]:
                    edges[name][target].append(node.lineno)
    return edges


def strongly_connected(nodes, edges) -> list[list[str]]:
    """Tarjan's strongly connected components of more than one node."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, {})):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def shortest_cycle(start: str, component: set[str], edges) -> list[str]:
    """A shortest path start -> ... -> start inside the component."""
    previous = {}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        for w in sorted(edges.get(v, {})):
            if w not in component:
                continue
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(previous[path[-1]])
                return [start, *reversed(path[:-1]), start]
            if w not in previous:
                previous[w] = v
                queue.append(w)
    return [start]


def describe(component: list[str], edges, modules) -> str:
    members = set(component)
    lines = [f"circle of {len(component)} modules: {', '.join(component)}"]
    cycle = shortest_cycle(component[0], members, edges)
    lines.append("  e.g. " + " -> ".join(cycle))
    for a in component:
        for b, at in sorted(edges.get(a, {}).items()):
            if b in members:
                where = modules[a].relative_to(ROOT)
                lines.append(f"    {a} -> {b}  ({where}:{', '.join(map(str, sorted(at)))})")
    return "\n".join(lines)


def test_the_import_graph_has_no_circles():
    modules = module_files()
    assert "jaxsim.campaign.runner" in modules and "envs" in modules
    edges = import_edges(modules)
    circles = strongly_connected(modules, edges)
    report = "\n".join(describe(c, edges, modules) for c in circles)
    print(report)
    assert not circles, f"{len(circles)} import circle(s):\n{report}"


def test_the_graph_sees_deferred_relative_and_from_imports():
    modules = module_files()
    edges = import_edges(modules)
    assert "jaxsim.campaign.scenarios" in edges["jaxsim.campaign.runner"]  # `from .scenarios import ...`
    assert "jaxsim" in edges["jaxsim.campaign.runner"]  # `from .. import ARCSEC`: a name, not a module
    assert "jaxsim.simulate" in edges["jaxsim.campaign.runner"]  # inside _jitted()
    toy = {"a": {"b": [1]}, "b": {"c": [2]}, "c": {"a": [3]}, "d": {"a": [4]}}
    assert strongly_connected("abcd", toy) == [["a", "b", "c"]]
    assert shortest_cycle("a", {"a", "b", "c"}, toy) == ["a", "b", "c", "a"]


def test_no_private_names_cross_module_boundaries():
    """`from jaxsim.x import _name`, or `module._name` of an imported module, between modules of the packages:
    a private name belongs to its module. Lists every offence with file:line."""
    modules = module_files()
    offences = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _imports(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            base = from_base(node, package)
            if base.split(".")[0] not in PACKAGES:
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    offences.append(f"{path.relative_to(ROOT)}:{node.lineno}: {base}.{alias.name}")
        # module._name: a private attribute of an imported module of the packages
        bound = set()
        for node in _imports(tree):
            if isinstance(node, ast.Import):
                bound |= {a.asname for a in node.names if a.asname and a.name in modules}
            else:
                base = from_base(node, package)
                bound |= {a.asname or a.name for a in node.names if f"{base}.{a.name}" in modules}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                offences.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value.id}.{node.attr}")
    assert not offences, "private names imported across modules:\n" + "\n".join(offences)
