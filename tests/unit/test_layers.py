"""The layering of docs/architecture.md, enforced: ``planners`` is pure computation and
imports nothing of ``sitl_bridge``; the vehicle side (``sitl_bridge.world``,
``sitl_bridge.mavlink``, ``serve``) never loads CasADi, so ``serve`` runs where CasADi is not
installed; and the package's imports have no circle."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _modules() -> dict[str, Path]:
    mods = {}
    for package in ("planners", "sitl_bridge"):
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = path
    return mods


def _runtime_imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules ``name`` imports when it runs (not those under TYPE_CHECKING)."""
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, *([node.module] if node.module else [])])
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return {m for m in found if m in known and m != name}


def test_planners_import_nothing_of_the_bridge():
    mods = _modules()
    for name, path in mods.items():
        if name.split(".")[0] == "planners":
            bridge = {m for m in _runtime_imports(name, path, set(mods)) if m.startswith("sitl")}
            assert not bridge, (name, bridge)


def test_the_imports_have_no_circle():
    mods = _modules()
    graph = {n: _runtime_imports(n, p, set(mods)) for n, p in mods.items()}
    # a package's __init__ importing its own modules is not a circle through them
    graph = {n: {d for d in deps if not d.startswith(n + ".")} for n, deps in graph.items()}
    state: dict[str, int] = {}
    circles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                circles.append([*path[path.index(dep) :], dep])
            elif dep not in state:
                visit(dep, [*path, dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not circles, circles


BLOCK_CASADI = """
import importlib.abc, sys

class NoCasadi(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "casadi" or name.startswith("casadi."):
            raise ModuleNotFoundError("No module named 'casadi'", name=name)
        return None

sys.meta_path.insert(0, NoCasadi())
"""


def test_the_vehicle_side_and_serve_run_without_casadi():
    """``serve`` flies example1's vehicles for a few simulated seconds in a Python where
    ``import casadi`` fails, as it does where CasADi is not installed."""
    code = (
        BLOCK_CASADI
        + f"""
import sitl_bridge.world.world, sitl_bridge.world.referee, sitl_bridge.mavlink.vehicle
from sitl_bridge.scenario import load_scenario
from sitl_bridge.serve import serve
result = serve(load_scenario({str(ROOT / "scenarios" / "example1.yaml")!r}),
               backend="kinematic", realtime=20.0, base_port=0, max_time_s=2.0,
               announce=lambda line: None)
assert "casadi" not in sys.modules
print("served", result.end_time_s)
"""
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("served"), proc.stdout


def test_no_private_name_is_imported_across_modules():
    """Issue 18: a name another module of the package needs is public (no ``from m import _x``
    in planners/ or sitl_bridge/)."""
    found = []
    for path in sorted([*(ROOT / "planners").rglob("*.py"), *(ROOT / "sitl_bridge").rglob("*.py")]):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in (
                "planners",
                "sitl_bridge",
            ):
                found += [
                    f"{path.relative_to(ROOT)}: {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_") and a.name != "__version__"
                ]
    assert not found, found
