"""The package's shape, read from its source with `ast`: no import cycle, imports pointing one way
between stages, nothing done at import, no module over 500 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "bipednav_cli"
MAX_LINES = 500

FORBIDDEN = {
    "sim": {"planning", "experiment", "model_error", "gp", "report", "commands"},
    "planning": {"gp", "sim", "experiment", "model_error", "report", "commands"},
    "locomotion": {"planning", "sim", "gp", "experiment", "model_error", "report", "commands"},
    "terrain": {"planning", "sim", "gp", "experiment", "model_error", "report", "commands", "locomotion"},
    "gp": {"planning", "sim", "experiment", "model_error", "report", "commands", "locomotion"},
    "model_error": {"experiment", "planning", "report", "commands"},
    "sensing": {"planning", "sim", "gp", "experiment", "model_error", "report", "commands"},
    "report": {"commands"},
    "experiment": {"commands"},
}
"""Stages a stage must never import (DESIGN.md): simulators walk a StepPlan and import no planner;
planners never see the GP; model_error does not import the experiment."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path, top_level_only: bool) -> set[str]:
    tree = ast.parse(path.read_text())
    is_package = path.name == "__init__.py"
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_package, node)
            if target.startswith("bipednav_cli"):
                found.add(target)
                found.update(f"{target}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("bipednav_cli"))
    return found


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


MODULES = _modules()


def _edges(top_level_only: bool) -> dict[str, set[str]]:
    edges = {}
    for module, path in MODULES.items():
        targets = set()
        for name in _imports(module, path, top_level_only):
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != module:
                targets.add(name)
        edges[module] = targets
    return edges


def test_no_import_cycle_among_module_level_imports():
    edges = _edges(top_level_only=True)
    # A package's own __init__ importing its submodules is not a cycle of the design.
    for module in edges:
        edges[module] = {t for t in edges[module] if not module.startswith(t + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module)


@pytest.mark.parametrize("stage", sorted(FORBIDDEN))
def test_stage_imports_point_one_way(stage):
    bad = []
    for module, targets in _edges(top_level_only=False).items():
        if _stage(module) != stage:
            continue
        for target in targets:
            if _stage(target) in FORBIDDEN[stage]:
                bad.append(f"{module} imports {target}")
    assert not bad, "; ".join(sorted(bad))


def test_nothing_switches_jax_settings_at_import():
    offenders = []
    for module, path in MODULES.items():
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
                text = ast.unparse(node.value)
                if "config.update" in text or "mallopt" in text:
                    offenders.append(f"{module}: {text}")
    assert not offenders, offenders


def test_no_module_over_500_lines():
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long
