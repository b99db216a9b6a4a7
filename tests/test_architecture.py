"""The import graph of the package: data flows one way through the stages, the library never
imports the CLI, and no module imports itself back through others.

Stages, lowest first: errors/data/jsonio/yamlio/outputs/procs → machines → dynamics → sim →
trajectory, routing → mission → batch; ident beside the model stages, cli on top. Every import
counts, including those inside functions (they hide circles); imports guarded by
``TYPE_CHECKING`` do not (they exist for the type checker only).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

import planner

PKG = Path(planner.__file__).resolve().parent

# stage -> the stages its modules may import (itself always)
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "data": {"errors"},
    "jsonio": set(),
    "yamlio": {"errors"},
    "outputs": {"errors", "procs"},
    "procs": set(),
    "lazy": set(),
    "gis": {"errors"},
    "machines": {"errors", "data", "yamlio"},
    "dynamics": {"errors", "data", "machines"},
    "sim": {"errors", "data", "machines", "dynamics"},
    "trajectory": {"errors", "data", "machines", "dynamics", "sim"},
    "routing": {"errors", "data", "yamlio", "gis", "machines", "dynamics"},
    "export": {"errors", "data", "machines", "dynamics", "trajectory"},
    "mission": {"errors", "data", "jsonio", "yamlio", "outputs", "procs", "gis", "machines",
                "dynamics", "trajectory", "routing", "export"},
    "batch": {"errors", "data", "jsonio", "yamlio", "outputs", "procs", "gis", "machines",
              "dynamics", "sim", "trajectory", "routing", "export", "mission"},
    "service": {"errors", "data", "jsonio", "yamlio", "outputs", "procs", "gis", "machines",
                "dynamics", "trajectory", "routing", "export", "mission", "batch"},
    "ident": {"errors", "data", "jsonio", "yamlio", "machines", "dynamics", "sim", "trajectory"},
}  # fmt: skip
for _deps in ALLOWED.values():
    _deps.add("lazy")  # the PEP 562 helper of the stage packages' __init__
KNOWN_EXCEPTIONS: set[tuple[str, str]] = set()
"""Edges allowed against the rule (none)."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in PKG.rglob("*.py"):
        parts = path.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: Path) -> Iterator[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            yield mod
            yield from (f"{mod}.{a.name}" for a in node.names)


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(m, p) if i in mods and i != m} for m, p in mods.items()}


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_library_never_imports_the_cli() -> None:
    bad = [
        (m, d)
        for m, deps in _graph().items()
        if _stage(m) != "cli"
        for d in deps
        if _stage(d) == "cli"
    ]
    assert not bad, bad


def test_stages_import_only_lower_stages() -> None:
    bad = []
    for m, deps in _graph().items():
        here = _stage(m)
        if here in ("", "cli"):
            continue
        for d in deps:
            there = _stage(d)
            allowed = not there or there == here or there in ALLOWED.get(here, set())
            if not allowed and (m, d) not in KNOWN_EXCEPTIONS:
                bad.append(f"{m} imports {d}")
    assert not bad, "\n".join(bad)


def test_no_import_circles() -> None:
    # Tarjan's strongly connected components over modules. A package's __init__ importing its
    # own submodules (or a submodule importing its package) is not counted: every package
    # re-exports its submodules that way.
    def related(a: str, b: str) -> bool:
        return a.startswith(b + ".") or b.startswith(a + ".")

    units = {m: {d for d in deps if not related(m, d)} for m, deps in _graph().items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in units.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(units):
        if v not in index:
            visit(v)
    assert not circles, circles


def test_trajectory_and_mission_reach_sim_only_through_verify() -> None:
    """The simulator is the verification's business: model pieces the planner needs live in
    ``planner.dynamics``, and the only door from the planning stages into ``sim`` is
    ``planner.trajectory.verify``."""
    bad = [
        f"{m} imports {d}"
        for m, deps in _graph().items()
        if _stage(m) in ("trajectory", "mission") and m != "planner.trajectory.verify"
        for d in deps
        if _stage(d) == "sim"
    ]
    assert not bad, "\n".join(bad)


def test_loading_the_mission_stage_does_not_load_the_report_stack() -> None:
    # `planner check` and the batch workers import planner.mission; matplotlib is loaded only
    # when a report is written
    import subprocess
    import sys

    code = "import sys, planner.mission; print('matplotlib' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=PKG.parent
    )
    assert out.stdout.strip() == "False"


LAZY_PACKAGES = ["planner.batch", "planner.dynamics", "planner.mission", "planner.routing",
                 "planner.trajectory"]  # fmt: skip


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_every_public_name_of_a_lazy_package_resolves(package: str) -> None:
    import importlib

    mod = importlib.import_module(package)
    missing = [n for n in mod.__all__ if getattr(mod, n, None) is None]
    assert not missing, f"{package}: {missing} in __all__ do not resolve"
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        _ = mod.no_such_name


def test_checking_a_mission_loads_no_planning_library() -> None:
    # `planner check` validates a mission (schema, site, DEM, machines, stop candidates): it
    # must start fast, so it loads neither the solvers nor the router nor the simulator
    import subprocess
    import sys

    heavy = ["pinocchio", "casadi", "numba", "ompl", "toppra", "ruckig", "matplotlib",
             "scipy.ndimage", "planner.trajectory.api", "planner.sim"]  # fmt: skip
    code = (  # the entry ends the process (os._exit) after the exit handlers: look there
        "import atexit, sys\n"
        f"atexit.register(lambda: print([m for m in {heavy!r} if m in sys.modules]))\n"
        "from planner.cli.main import main\n"
        "sys.argv = ['planner', 'check', 'missions/auger_3x3.yaml']\n"
        "main()\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=PKG.parent
    )
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
