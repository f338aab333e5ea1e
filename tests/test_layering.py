"""The package's architecture, checked over the import graph (from the source, by AST).

* no import cycle between the package's modules (function-level imports included);
* no module imports a private name (``_name``) of another module, or reads one as an
  attribute of an imported module;
* the layering rule: a module imports only from its own layer or the layers below it
  (:data:`LAYERS`, lowest first). The rule is written for the layout with subpackages
  (``base/``, ``engine/``, ``harness/``); for the flat layout of today it is checked with
  the same layer order applied to where each module lives now (:data:`FLAT`), and modules
  known to break it are listed in :data:`KNOWN` with the reason, so a new break fails;
* validating a study imports no compiled code (numba stays unimported).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "tamerbench"

#: Layers, lowest first: a module may import from its own layer and those before it.
LAYERS = ("base", "schema", "tasks", "oracles", "trainers", "engine", "harness", "report",
          "app")

#: Where each module lives after the move (prefix of the dotted name -> layer).
SUBPACKAGES = {
    "tamerbench.base": "base",
    "tamerbench.gym_ids": "base",
    "tamerbench.spec": "schema",
    "tamerbench.trainers.schema": "schema",
    "tamerbench.trainers.presets": "schema",  # preset values: data the schema resolves
    "tamerbench.trainers": "trainers",
    "tamerbench.tasks": "tasks",
    "tamerbench.oracles": "oracles",
    "tamerbench.engine": "engine",
    "tamerbench.run": "engine",
    "tamerbench.harness": "harness",
    "tamerbench.results": "harness",
    "tamerbench.report": "report",
    "tamerbench.live": "app",
    "tamerbench.calibration": "app",
    "tamerbench.bench": "app",
    "tamerbench.cli": "app",
    "tamerbench.__main__": "app",
}

#: The same layers for the flat layout of today.
FLAT = {
    **{f"tamerbench.{m}": "base" for m in ("_jit", "_numba_cache", "errors", "ranges",
                                           "atomic", "gym_ids")},
    "tamerbench.spec": "schema",
    "tamerbench.trainers.schema": "schema",
    "tamerbench.trainers.presets": "schema",  # preset values: data the schema resolves
    "tamerbench.trainers": "trainers",
    "tamerbench.tasks": "tasks",
    "tamerbench.oracles": "oracles",
    **{f"tamerbench.{m}": "engine" for m in ("features", "sarsa", "hhat", "credit",
                                             "combine", "run")},
    **{f"tamerbench.{m}": "harness" for m in ("study", "execute", "results", "progress")},
    "tamerbench.report": "report",
    "tamerbench.live": "app",
    "tamerbench.calibration": "app",
    "tamerbench.bench": "app",
    "tamerbench.cli": "app",
    "tamerbench.__main__": "app",
}

#: Imports that break the layering today, with the reason; anything else fails.
KNOWN: dict[tuple[str, str], str] = {}


def _modules() -> dict[str, Path]:
    """Dotted name -> file of every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(module: str, level: int, current: str, is_package: bool) -> str:
    if level == 0:
        return module
    base = current.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _imports(name: str) -> list[tuple[str, str | None, int]]:
    """(imported module, imported name or None, line) of every import in module ``name``."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(node.module or "", node.level, name, path.name == "__init__.py")
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.append((sub, None, node.lineno) if sub in MODULES else
                           (mod, a.name, node.lineno))
    return [(m, n, line) for m, n, line in out if m == "tamerbench" or
            m.startswith("tamerbench.")]


def _owner(module: str) -> str | None:
    """The package module a dotted import name refers to (longest existing prefix)."""
    parts = module.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for name in MODULES:
        for mod, _, _ in _imports(name):
            target = _owner(mod)
            if target and target != name and target != "tamerbench":
                graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    assert _cycles(_graph()) == []


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _private_uses(name: str) -> list[str]:
    bad = []
    for mod, imported, line in _imports(name):
        if imported and imported.startswith("_") and not imported.startswith("__"):
            bad.append(f"{name}:{line}: from {mod} import {imported}")
    tree = ast.parse(MODULES[name].read_text())
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    aliases[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(node.module or "", node.level, name,
                           MODULES[name].name == "__init__.py")
            for a in node.names:
                if f"{mod}.{a.name}" in MODULES:
                    aliases[a.asname or a.name] = f"{mod}.{a.name}"
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases and node.attr.startswith("_")
                and not node.attr.startswith("__")):
            bad.append(f"{name}:{node.lineno}: {aliases[node.value.id]}.{node.attr}")
    return bad


def test_no_module_imports_a_private_name_of_another():
    assert [b for name in MODULES for b in _private_uses(name)] == []


def _layer(module: str, layout: dict[str, str]) -> str | None:
    best = None
    for prefix, layer in layout.items():
        if (module == prefix or module.startswith(prefix + ".")) and (
                best is None or len(prefix) > len(best[0])):
            best = (prefix, layer)
    return best[1] if best else None


def _layout() -> tuple[str, dict[str, str]]:
    moved = (PACKAGE / "base").is_dir() and (PACKAGE / "engine").is_dir()
    return ("subpackages", SUBPACKAGES) if moved else ("flat", FLAT)


def test_every_module_has_a_layer():
    _, layout = _layout()
    assert [m for m in MODULES if m != "tamerbench" and _layer(m, layout) is None] == []


def test_imports_run_down_the_layers():
    kind, layout = _layout()
    bad = []
    graph = _graph()
    for name, targets in graph.items():
        if name == "tamerbench":
            continue
        mine = LAYERS.index(_layer(name, layout))
        for t in sorted(targets):
            if LAYERS.index(_layer(t, layout)) > mine and (name, t) not in KNOWN:
                bad.append(f"{name} ({_layer(name, layout)}) imports {t} "
                           f"({_layer(t, layout)})")
    assert bad == [], f"layout {kind}"


def test_validating_imports_no_compiled_code():
    study = "tamerbench.harness.study" if (PACKAGE / "harness").is_dir() else "tamerbench.study"
    code = (f"import sys, {study}, tamerbench.cli\n"
            "tamerbench.cli.main(['validate', 'studies/quickstart.toml'])\n")
    check = "import sys; assert 'numba' not in sys.modules, 'numba imported'"
    res = subprocess.run([sys.executable, "-c", f"import {study}; " + check],
                         capture_output=True, text=True, cwd=PACKAGE.parent)
    assert res.returncode == 0, res.stderr
    res = subprocess.run([sys.executable, "-c", code + check], capture_output=True, text=True,
                         cwd=PACKAGE.parent)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("name", ["tamerbench.run", "tamerbench.trainers.build"])
def test_the_checks_see_the_package(name):
    assert name in MODULES and _imports(name)
