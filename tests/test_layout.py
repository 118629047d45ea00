"""The layout keeps the data flow: no import cycle, no import from downstream, small modules.

The order is the README's Layout section: a module may import only from its own stage or a stage
above it. Package ``__init__`` files re-export their stage, so they belong to it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planner", "server", "benchmarks", "cli")

# Upstream first. A module belongs to the longest prefix listed here.
STAGES = (
    "planner.errors",
    "planner.robot",
    "planner.obstacles",
    "planner.geometry",
    "planner.kinematics",
    "planner.database",
    "planner.collision",
    "planner.refine",
    "planner.omrm",
    "planner.astar",
    "planner.safety",
    "planner.rrt",
    "planner.fallback",
    "planner.hybrid",
    "planner.scenarios",
    "planner",
    "server.settings",
    "server.errors",
    "server.api.schemas",
    "server.live",
    "server.controller",
    "server.viewer",
    "server.precompile",
    "server.runtime",
    "server.deps",
    "server.api",
    "server.main",
    "server.serve",
    "server.clients",
    "server",
    "benchmarks",
    "cli",
)
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
LIBRARY = ("planner", "server")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports (``from pkg import submodule`` counts as the submodule)."""
    found: set[str] = set()
    is_package = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            subs = [f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in MODULES]
            found.update(subs)
            if len(subs) < len(node.names):
                found.add(module)
    return {m for m in found if m in MODULES and m != name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _stage(name: str) -> int:
    best = max((s for s in STAGES if name == s or name.startswith(s + ".")), key=len)
    return STAGES.index(best)


def test_no_module_imports_from_a_stage_downstream_of_it():
    wrong = [
        f"{m} ({STAGES[_stage(m)]}) imports {d} ({STAGES[_stage(d)]})"
        for m, deps in GRAPH.items()
        for d in sorted(deps)
        if _stage(d) > _stage(m)
    ]
    assert not wrong, "\n".join(wrong)


def test_there_is_no_import_cycle():
    # Tarjan's strongly connected components; a component of more than one module is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH[v]:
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
                cycles.append(sorted(component))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_every_stage_in_the_order_exists_and_every_module_has_one():
    for stage in STAGES:
        assert stage in MODULES or any(m.startswith(stage + ".") for m in MODULES), stage
    for name in MODULES:
        _stage(name)


def _is_kernel(node: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) or "numba" in ast.unparse(d) for d in node.decorator_list)


@pytest.mark.parametrize("package", LIBRARY)
def test_library_modules_and_functions_stay_small(package):
    too_long = []
    for name, path in MODULES.items():
        if not name.startswith(package):
            continue
        source = path.read_text()
        lines = source.count("\n")
        if lines > MAX_MODULE_LINES:
            too_long.append(f"{path.relative_to(ROOT)}: {lines} lines")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not _is_kernel(node):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    too_long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {length} lines")
    assert not too_long, "\n".join(too_long)


def test_compiled_kernels_state_their_array_shapes():
    missing = []
    for name, path in MODULES.items():
        if not name.startswith(LIBRARY):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and _is_kernel(node):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                doc = ast.get_docstring(node) or ""
                if length > MAX_FUNCTION_LINES and "(" not in doc:
                    missing.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}")
    assert not missing, "long compiled kernels without a docstring stating their array shapes: " + ", ".join(
        missing
    )


def test_public_surfaces_export_no_private_names():
    import importlib

    private = []
    for name in (
        "planner",
        *(m for m in MODULES if m.startswith("planner.") and MODULES[m].name == "__init__.py"),
    ):
        module = importlib.import_module(name)
        private += [f"{name}.{n}" for n in getattr(module, "__all__", ()) if n.startswith("_")]
    assert not private, private


def test_server_uses_only_the_planners_public_api():
    reaching = [
        f"{m} imports {d}"
        for m, deps in GRAPH.items()
        if m.startswith("server")
        for d in sorted(deps)
        if d.startswith("planner.")
    ]
    assert not reaching, "\n".join(reaching)
