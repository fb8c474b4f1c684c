"""The layering of nrotor_core (issue 12): imports only go down, and the schema stays light.

The module graph is read from the source with ``ast`` (not by importing), so a cycle held
open by an import inside a function would be found as well: every import must sit at the
top of its module.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "nrotor_core"
#: the configuration layers, bottom to top (issue 12): each may import only from its own or lower layers
LAYERS = [
    ("errors", "validation", "rotation", "markers", "files"),
    ("config", "describe"),
    ("actuators", "trim", "layouts"),
    ("preset", "yamlio"),
    ("changes",),
    ("presets", "userpresets"),
]


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> list[str]:
    if node.level == 0:
        base = node.module or ""
    else:
        parts = module.split(".")
        keep = len(parts) - node.level + (1 if is_package else 0)
        base = ".".join(parts[:keep] + ([node.module] if node.module else []))
    if not base.startswith("nrotor_core"):
        return []
    return [base] + [f"{base}.{a.name}" for a in node.names]


def _graph():
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph, late = {}, []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        top = set(map(id, tree.body))
        edges = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                targets = _resolve(name, path.name == "__init__.py", node)
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.startswith("nrotor_core")]
            else:
                continue
            targets = [t for t in targets if t in modules]
            if targets and id(node) not in top:
                late.append(f"{name}:{node.lineno}")
            edges.update(t for t in targets if t != name)
        graph[name] = edges
    return graph, late


def _cycle(graph):
    """One import cycle as a list of modules, or None (iterative DFS, colours)."""
    colour = dict.fromkeys(graph, 0)
    for start in graph:
        if colour[start]:
            continue
        stack = [(start, iter(sorted(graph[start])))]
        path = [start]
        colour[start] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                colour[node] = 2
                stack.pop()
                path.pop()
            elif colour[child] == 1:
                return path[path.index(child) :] + [child]
            elif colour[child] == 0:
                colour[child] = 1
                path.append(child)
                stack.append((child, iter(sorted(graph[child]))))
    return None


def test_the_module_graph_finds_a_cycle_when_there_is_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_nrotor_core_has_no_import_cycle():
    graph, _late = _graph()
    assert len(graph) > 30  # the walk saw the package
    assert _cycle(graph) is None


def test_every_import_sits_at_the_top_of_its_module():
    _, late = _graph()
    assert late == [], "imports inside functions or branches hide the layering: " + ", ".join(late)


def _layer(module: str):
    short = module.removeprefix("nrotor_core.")
    for i, names in enumerate(LAYERS):
        if short.split(".")[0] in names:
            return i
    return None


def test_configuration_layers_only_import_downwards():
    graph, _late = _graph()
    wrong = []
    for module, edges in graph.items():
        mine = _layer(module)
        if mine is None:
            continue
        for target in edges:
            theirs = _layer(target)
            if target != "nrotor_core" and (theirs is None or theirs > mine):
                wrong.append(f"{module} -> {target}")
    assert wrong == []


@pytest.mark.parametrize("module", ["nrotor_core.presets", "nrotor_core.changes", "nrotor_core.config.controller"])
def test_the_preset_schema_imports_neither_kernels_nor_python_control(module):
    code = (f"import sys, json, {module}\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'control') "
            "or m.startswith('nrotor_core.kernels'))))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []
