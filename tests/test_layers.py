"""Lower layers never import higher ones, and no modules import each other in a circle (the layer order is
written once, in docs/conventions.md, and checked here from the modules' imports)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from shared_paths import REPO

SRC = REPO / "src"
PACKAGE = SRC / "rig2wave"


def layer_order(text: str) -> dict[str, int]:
    """{unit: layer index} from the ```layers block of docs/conventions.md (first line = lowest)."""
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, "docs/conventions.md has no ```layers block"
    order = {}
    for i, line in enumerate(block.group(1).strip().splitlines()):
        for unit in line.split():
            assert unit not in order, f"'{unit}' is listed twice in the layers block"
            order[unit] = i
    return order


def module_name(path: Path) -> str:
    name = ".".join(path.relative_to(SRC).with_suffix("").parts)
    return name.removesuffix(".__init__")


def unit_of(module: str) -> str:
    """The top-level unit: 'rig2wave.render.raster' -> 'render'; the root package -> 'rig2wave'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "rig2wave"


def imports(path: Path, modules: set[str]) -> list[tuple[int, str]]:
    """(line, imported rig2wave module) for every import in the file, at any depth. ``from a.b import c``
    names the module a.b.c when that is a module, else a.b. In the root package only module-level imports
    count (its API is imported lazily, inside ``__getattr__``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if path == PACKAGE / "__init__.py" else list(ast.walk(tree))
    out = []
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.split(".")[0] == "rig2wave":
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                out.append((node.lineno, full if full in modules else node.module))
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            out.append((node.lineno, "<relative import>"))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "rig2wave"]
    return out


def import_graph() -> dict[str, list[tuple[int, str]]]:
    files = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: imports(p, set(files)) for m, p in files.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in graph or w == v:
                    continue
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_layer_order_parses_and_is_strict():
    order = layer_order("```layers\na b\nc\n```")
    assert order == {"a": 0, "b": 0, "c": 1}


def test_every_unit_has_a_layer():
    order = layer_order((REPO / "docs" / "conventions.md").read_text(encoding="utf-8"))
    units = {unit_of(m) for m in import_graph()}
    missing = sorted(units - set(order))
    assert not missing, f"add these to the ```layers block of docs/conventions.md: {missing}"
    stale = sorted(set(order) - units)
    assert not stale, f"the ```layers block of docs/conventions.md names units that do not exist: {stale}"


def violations(graph: dict[str, list[tuple[int, str]]], order: dict[str, int]) -> list[str]:
    """'module:line imports target ...' for every import that does not go to a strictly lower layer."""
    bad = []
    for module, targets in graph.items():
        a = unit_of(module)
        for line, target in targets:
            if target == "<relative import>":
                bad.append(f"{module}:{line} uses a relative import")
                continue
            b = unit_of(target)
            if b != a and not order.get(b, len(order)) < order.get(a, -1):
                bad.append(f"{module}:{line} imports {target} ({b} is not below {a})")
    return bad


def test_imports_only_look_down():
    order = layer_order((REPO / "docs" / "conventions.md").read_text(encoding="utf-8"))
    bad = violations(import_graph(), order)
    assert not bad, "imports that do not look down:\n" + "\n".join(bad)


def test_no_import_circles():
    graph = {m: {t for _, t in ts} for m, ts in import_graph().items()}
    found = cycles(graph)
    assert not found, f"modules that import each other: {found}"


def test_the_checks_catch_violations():
    """The checks themselves can fail: upward and peer edges and a two-module circle are found."""
    order = {"render": 4, "dynamics": 4, "style": 5}
    graph = {"rig2wave.render.raster": [(3, "rig2wave.style.stylize")],  # up
             "rig2wave.dynamics.chains": [(5, "rig2wave.render.camera")],  # a peer
             "rig2wave.style.stylize": [(7, "rig2wave.render.camera"), (8, "rig2wave.style.lines")],  # fine
             "rig2wave.render.camera": [(9, "<relative import>")]}
    assert violations(graph, order) == [
        "rig2wave.render.raster:3 imports rig2wave.style.stylize (style is not below render)",
        "rig2wave.dynamics.chains:5 imports rig2wave.render.camera (render is not below dynamics)",
        "rig2wave.render.camera:9 uses a relative import"]
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
