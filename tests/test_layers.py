"""The layer contract of the package, read from the source: no import cycles, and imports run one way.

Every module of ``tscdl_bayes`` is parsed with ``ast`` and every ``import`` / ``from ... import`` naming the package
is an edge of the import graph, those inside functions included (a lazy import is still a dependency). Imports by
name at run time (the preset registries of ``catalog.py``, the CLI's command table) are not edges: they are data.

Layers, lowest first; a module may import modules of its own group and of any lower layer, nothing else::

    cli -> compare -> config -> segmenter | report -> transitions -> changepoints -> states, features, ... -> data

``report/`` (reads results, writes files) sits beside the segmenter, so neither imports the other; it also imports
no change-point model.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "tscdl_bayes"

#: lowest first; each entry is a set of groups (a top-level module or subpackage of tscdl_bayes; "" is the package's
#: own __init__, the public API, which imports everything lazily by name and nothing statically)
LAYERS = [
    {"", "errors", "catalog"},
    {"params", "fileio", "parallel", "metrics"},
    {"data", "result", "fitfile"},
    {"states", "inference", "features", "draws"},
    {"changepoints"},
    {"transitions"},
    {"segmenter", "report"},
    {"config"},
    {"compare", "choice"},
    {"cli"},
]
#: imports the layers allow but the design does not: report/ only reads results and writes files
FORBIDDEN = {"report": {"config", "segmenter", "compare", "choice", "cli", "changepoints"}}


def _modules(root: Path = PACKAGE) -> dict[str, Path]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def import_graph(root: Path = PACKAGE) -> dict[str, dict[str, int]]:
    """module -> {imported module of the package: line of the first such import}."""
    modules = _modules(root)

    def owner(name: str) -> str | None:  # the module a dotted name lives in (a name inside it: its module)
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, dict[str, int]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: dict[str, int] = {}
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [owner(a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the package, up level - 1
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else owner(base) for a in node.names]
            for target in targets:
                if target and target != name and target.split(".")[0] == PACKAGE.name:
                    edges.setdefault(target, node.lineno)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """One import cycle (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, {})):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def group(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _rank() -> dict[str, int]:
    return {g: i for i, layer in enumerate(LAYERS) for g in layer}


def violations(graph: dict[str, dict[str, int]]) -> list[str]:
    """Every import that breaks the layering, as 'path:line: a imports b (why)'."""
    rank, modules, out = _rank(), _modules(), []
    for name, edges in sorted(graph.items()):
        g = group(name)
        for target, line in sorted(edges.items()):
            t = group(target)
            where = f"{modules[name].relative_to(PACKAGE.parent)}:{line}: {name} imports {target}"
            if t in FORBIDDEN.get(g, ()):
                out.append(f"{where} ({g}/ may not import {t})")
            elif t != g and rank[t] >= rank[g]:
                out.append(f"{where} ({t} is not below {g})")
    return out


def test_every_group_has_a_layer():
    groups = {group(m) for m in _modules()}
    assert groups - set(_rank()) == set(), "add the new module or subpackage to LAYERS"
    assert set(_rank()) - groups == set(), "LAYERS names a group the package no longer has"


def test_the_graph_sees_imports_inside_functions():
    graph = import_graph()
    # lazy imports inside functions: config builds segmenters; run_models writes each model's outputs
    assert "tscdl_bayes.segmenter" in graph["tscdl_bayes.config"]
    assert "tscdl_bayes.report.outputs" in graph["tscdl_bayes.compare"]
    assert "tscdl_bayes.report.arviz" in graph["tscdl_bayes.report.outputs"]
    assert "tscdl_bayes.compare" in graph["tscdl_bayes.cli.compare"]


def test_there_is_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_imports_run_down_the_layers():
    bad = violations(import_graph())
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


@pytest.mark.parametrize("source, target, kind", [
    ("tscdl_bayes.report.html", "tscdl_bayes.report.compare", "cycle"),  # compare already imports html
    ("tscdl_bayes.report.compare", "tscdl_bayes.config", "layer"),
    ("tscdl_bayes.report.plots", "tscdl_bayes.changepoints.base", "layer"),
    ("tscdl_bayes.segmenter", "tscdl_bayes.config", "layer"),
    ("tscdl_bayes.data.demo", "tscdl_bayes.states", "layer"),
    ("tscdl_bayes.inference.hmm", "tscdl_bayes.changepoints.arhmm", "layer"),
    ("tscdl_bayes.metrics", "tscdl_bayes.result", "layer"),
])
def test_a_bad_import_is_caught(source, target, kind):
    graph = import_graph()
    graph[source] = {**graph[source], target: 1}
    if kind == "cycle":
        assert find_cycle(graph) is not None
    else:
        assert [v for v in violations(graph) if f"{source} imports {target} " in v]
