"""House rules of the package (issue #13, "A house with rooms"), checked on the source alone.

* no import circle inside lcetaichi, counting imports inside functions and the modules that
  lcetaichi/cli.py imports by name (EXTRA_COMMANDS);
* each room imports only what ROOMS allows (docs/architecture.md);
* no module over MAX_MODULE_LINES lines and no function over MAX_FUNCTION_LINES lines.

Pure Python (ast): nothing of the package is imported, so these run in well under a second.
"""

from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lcetaichi"

# The targets are ~600 and ~80 lines; these are the hard limits.
MAX_MODULE_LINES = 650
MAX_FUNCTION_LINES = 90

# What each room may import from the package. A module's room is the longest key that is the
# module or a package above it. "only": every lcetaichi import must be one of these modules
# or inside one of these packages; "never": none may be. Imports of a package above the
# importing module (its own __init__ files) are not counted.
_ANALYTIC = ("lcetaichi.analytic", "lcetaichi.errors", "lcetaichi.args", "lcetaichi.light.masks")
ROOMS: dict[str, tuple[str, tuple[str, ...]]] = {
    "lcetaichi.scene": ("only", ("lcetaichi.scene", "lcetaichi.errors")),
    "lcetaichi.fe": ("only", ("lcetaichi.fe", "lcetaichi.backend", "lcetaichi.errors")),
    "lcetaichi.light": ("only", ("lcetaichi.light", "lcetaichi.fe", "lcetaichi.backend", "lcetaichi.errors")),
    "lcetaichi.io": ("never", ("lcetaichi.sim",)),
    "lcetaichi.analytic": ("only", _ANALYTIC),
    # the analytic CLI face and its figures write through the shared output helpers
    "lcetaichi.analytic.cli": ("only", _ANALYTIC + ("lcetaichi.io.output",)),
    "lcetaichi.analytic.plots": ("only", _ANALYTIC + ("lcetaichi.io.output",)),
}


# --------------------------------------------------------------------------------------------
# The package's modules and their imports


@lru_cache(maxsize=None)
def modules() -> dict[str, Path]:
    """Dotted name -> file of every module of the package (a package is its __init__)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_package(name: str) -> bool:
    return modules()[name].name == "__init__.py"


def _containing(name: str) -> str | None:
    """The longest package module that is ``name`` or holds it, or None outside the package."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in modules():
            return candidate
    return None


def _absolute(module: str, node: ast.ImportFrom) -> str:
    """The absolute name a (possibly relative) ``from X import`` refers to."""
    if not node.level:
        return node.module or ""
    base = module.split(".")
    base = base if _is_package(module) else base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(module: str, node: ast.AST) -> list[str]:
    """The package modules one import statement names (submodules, not the packages above)."""
    if isinstance(node, ast.Import):
        names = [_containing(a.name) for a in node.names]
    else:
        base = _absolute(module, node)
        names = []
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            names.append(sub if sub in modules() else _containing(base))
    return [n for n in names if n is not None]


def _extra_commands() -> list[str]:
    """The modules lcetaichi/cli.py imports with importlib, from its EXTRA_COMMANDS list."""
    tree = ast.parse(modules()["lcetaichi.cli"].read_text(encoding="utf-8"))
    for node in tree.body:
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
        if isinstance(target, ast.Name) and target.id == "EXTRA_COMMANDS":
            return list(ast.literal_eval(node.value))
    raise AssertionError("lcetaichi/cli.py has no EXTRA_COMMANDS list")


@lru_cache(maxsize=None)
def direct_imports() -> dict[str, frozenset[str]]:
    """Module -> the package modules it imports anywhere in its source (functions included)."""
    out = {}
    for name, path in modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        found = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                found.update(_targets(name, node))
        if name == "lcetaichi.cli":
            found.update(n for n in _extra_commands() if n in modules())
        out[name] = frozenset(found)
    return out


def _own_init(importer: str, target: str) -> bool:
    """Whether ``target`` is a package holding ``importer`` (or ``importer`` itself)."""
    return importer == target or importer.startswith(target + ".")


def import_graph() -> dict[str, set[str]]:
    """Module -> modules that importing it runs: each target and the packages above it, less the
    importer's own packages (importing lcetaichi.fe.mesh runs lcetaichi/fe/__init__.py too)."""
    graph = {}
    for name, targets in direct_imports().items():
        edges = set()
        for target in targets:
            parts = target.split(".")
            for n in range(1, len(parts) + 1):
                step = ".".join(parts[:n])
                if step in modules() and not _own_init(name, step):
                    edges.add(step)
        graph[name] = edges
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One circle (a, b, ..., a) through each strongly connected group of modules (Tarjan)."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1 or v in graph.get(v, ()):
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_circle_in(graph, group) for group in groups]


def _circle_in(graph: dict[str, set[str]], group: set[str]) -> list[str]:
    """A shortest circle from the group's first module back to it, staying inside the group."""
    start = min(group)
    paths, seen = [[start]], {start}
    while paths:
        path = paths.pop(0)
        for w in sorted(graph[path[-1]] & group):
            if w == start:
                return path + [start]
            if w not in seen:
                seen.add(w)
                paths.append(path + [w])
    raise AssertionError(f"no circle in {group}")


# --------------------------------------------------------------------------------------------
# The rules


def test_the_checker_sees_every_room_and_function_level_imports():
    names = modules()
    for room in ("lcetaichi.fe", "lcetaichi.light", "lcetaichi.sim", "lcetaichi.io", "lcetaichi.analytic",
                 "lcetaichi.scene", "lcetaichi.cli"):
        assert room in names, room
    # cli imports its commands inside functions and by name: both count
    assert "lcetaichi.scene.schema" in direct_imports()["lcetaichi.cli"]
    assert set(_extra_commands()) <= direct_imports()["lcetaichi.cli"]
    stmt = ast.parse("from ..errors import LceError\nfrom . import mesh\nfrom lcetaichi import backend").body
    assert [_targets("lcetaichi.fe.engine", node) for node in stmt] == [
        ["lcetaichi.errors"], ["lcetaichi.fe.mesh"], ["lcetaichi.backend"]]
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    stmt = ast.parse("from ..errors import LceError\nfrom . import mesh\nfrom lcetaichi import backend").body
    assert [_targets("lcetaichi.fe.engine", node) for node in stmt] == [
        ["lcetaichi.errors"], ["lcetaichi.fe.mesh"], ["lcetaichi.backend"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles():
    found = circles(import_graph())
    assert not found, "import circles inside lcetaichi (function-level imports count):\n" + "\n".join(
        "  " + " -> ".join(c) for c in found)


def _room(module: str) -> str | None:
    rooms = [r for r in ROOMS if _own_init(module, r)]
    return max(rooms, key=len) if rooms else None


def test_rooms_import_only_what_they_may():
    bad = []
    for module, targets in sorted(direct_imports().items()):
        room = _room(module)
        if room is None:
            continue
        kind, listed = ROOMS[room]
        for target in sorted(targets):
            if _own_init(module, target):
                continue
            inside = any(_own_init(target, entry) for entry in listed)
            if inside != (kind == "only"):
                bad.append(f"  {module} imports {target} ({room}: {kind} {', '.join(listed)})")
    assert not bad, "imports that break the room rules:\n" + "\n".join(bad)


def test_no_module_or_function_too_long():
    bad = []
    for name, path in modules().items():
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(PACKAGE.parent)
        count = len(text.splitlines())
        if count > MAX_MODULE_LINES:
            bad.append(f"  {rel}: {count} lines (module limit {MAX_MODULE_LINES})")
        for node in ast.walk(ast.parse(text, filename=str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    bad.append(f"  {rel}:{node.lineno} {node.name}: {length} lines "
                               f"(function limit {MAX_FUNCTION_LINES})")
    assert not bad, "too long:\n" + "\n".join(bad)


# --------------------------------------------------------------------------------------------
# Seams (issue #22): private names stay in their module; tests tune solvers by their options

TESTS = PACKAGE.parent / "tests"
# The solver modules: a test sets their tuning through their options, never by patching them.
SOLVER_MODULES = ("lcetaichi.sim.quasistatic", "lcetaichi.sim.explicit", "lcetaichi.sim.stages",
                  "lcetaichi.sim.solver", "lcetaichi.sim.chunks", "lcetaichi.fe.equilibrium",
                  "lcetaichi.fe.implicit", "lcetaichi.fe.newton")


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _module_names(tree: ast.AST) -> dict[str, str]:
    """Local name -> the lcetaichi module (or module.attribute) it was imported as."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("lcetaichi"):
                    out[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("lcetaichi"):
            for a in node.names:
                out[a.asname or a.name] = f"{node.module}.{a.name}"
    return out


def private_uses(source: str, module: str) -> list[str]:
    """Where `source` (the module `module`) imports or reads another module's private names."""
    tree = ast.parse(source)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _absolute(module, node) if node.level else (node.module or "")
            if target.startswith("lcetaichi") and target != module:
                found += [f"{node.lineno}: from {target} import {a.name}" for a in node.names
                          if _private(a.name)]
    names = _module_names(tree)
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in names and _private(node.attr)):
            found.append(f"{node.lineno}: {node.value.id}.{node.attr} ({names[node.value.id]})")
    return found


def test_no_module_imports_another_modules_private_names():
    bad = [f"  {path.relative_to(PACKAGE.parent)}:{hit}" for name, path in modules().items()
           for hit in private_uses(path.read_text(encoding="utf-8"), name)]
    assert not bad, "private names used outside their module:\n" + "\n".join(bad)


def solver_patches(source: str) -> list[str]:
    """Where a test replaces a solver module's constant or private function (monkeypatch.setattr
    or an assignment), or any of a solver module's attributes by its dotted name."""
    tree = ast.parse(source)
    names = _module_names(tree)

    def solver(name: str) -> bool:
        return any(name == m or name.startswith(m + ".") for m in SOLVER_MODULES)

    found = []
    for node in ast.walk(tree):
        target = attr = None
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr in ("setattr", "delattr") and node.args):
            first = node.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str) and solver(first.value):
                found.append(f"{node.lineno}: monkeypatch of {first.value}")
                continue
            if isinstance(first, ast.Name) and len(node.args) > 1 and isinstance(node.args[1], ast.Constant):
                target, attr = first.id, str(node.args[1].value)
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name):
                    target, attr = t.value.id, t.attr
        if target in names and solver(names[target]) and (attr.isupper() or _private(attr)):
            found.append(f"{node.lineno}: {names[target]}.{attr} replaced")
    return found


def test_the_seam_checks_catch_what_they_should():
    patched = ("from lcetaichi.sim import quasistatic\nfrom lcetaichi.fe import equilibrium as eq\n"
               "def test(mp):\n    mp.setattr(quasistatic, 'MAX_PROBES', 0)\n"
               "    mp.setattr(eq, '_line_search', None)\n    eq.NEAR_MOVE = 1\n"
               "    mp.setattr('lcetaichi.sim.stages.SOLVERS', {})\n"
               "    mp.setattr(quasistatic, 'QuasiStaticOptions', None)\n")
    assert len(solver_patches(patched)) == 4  # not the public class
    private = ("from lcetaichi.io.output import _json_safe\nfrom lcetaichi.io import output\n"
               "from . import _own\nx = output._json_safe(1) + output.json_safe(2)\n")
    assert len(private_uses(private, "lcetaichi.io.bands")) == 3


def test_no_test_patches_a_solver_module():
    bad = [f"  tests/{path.name}:{hit}" for path in sorted(TESTS.glob("*.py"))
           for hit in solver_patches(path.read_text(encoding="utf-8"))]
    assert not bad, ("tests that patch a solver module (set its options instead: "
                     "QuasiStaticOptions, scene keys):\n" + "\n".join(bad))
