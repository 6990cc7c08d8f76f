"""The flow runs one way (docs/architecture.md): the rules of the layout, checked on every import.

Every ``import`` statement of the package is read from the source — at module level, inside a
function or under ``TYPE_CHECKING`` — so a lazy import cannot hide an arrow. The checks:

* each top-level part imports only the parts `ALLOWED` lists for it (a part that reads logs,
  runs replays or draws pages is named where it may be used, nowhere else);
* no import cycle between any two modules of the package (inside a part too: a package's
  modules import the module that defines a name, not the package's ``__init__``);
* importing a part in a fresh interpreter loads no part it may not reach through the allowed
  arrows;
* an import inside a function says why it is there (a ``# lazy: …`` comment on its line or the
  line above): start-up, an optional dependency, a compiled kernel;
* no module outside ``trackan/control/`` compares a value with a controller's name: what a
  controller is and does is asked of the registry.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "trackan"

#: the data model and the shared helpers at the bottom: every part may import them
BASE = frozenset({"errors", "_version", "_toml", "_text", "_atomic", "_numba", "_progress", "run",
                  "metrics"})

#: part → the parts it may import (besides `BASE` and itself), in the order of the flow
ALLOWED: dict[str, frozenset[str]] = {
    **{b: BASE for b in BASE},
    "model": BASE,                                         # physics
    "io": BASE,                                            # log formats → FieldRun
    "control": BASE | {"model"},                           # the controllers and their registry
    "engine": BASE | {"model", "control"},                 # replay on a plant
    "identify": BASE | {"model"},                          # estimation of the plant
    "predict": BASE | {"model", "control", "engine", "identify"},  # … and of predictions
    "analysis": BASE | {"model", "io", "control", "engine", "identify", "predict"},
    "report": BASE | {"analysis"},                         # renders an Analysis, a Comparison
    "batch": BASE | {"io", "analysis", "report"},          # campaigns on Dask
    "cli": BASE | {"model", "io", "control", "engine", "identify", "predict", "analysis",
                   "report", "batch"},
    "__main__": frozenset({"cli"}),
}


def _module_of(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _part(module: str) -> str:
    bits = module.split(".")
    return bits[1] if len(bits) > 1 else "__init__"


def _type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _walk(tree: ast.Module) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool, bool]]:
    """Every import with (inside a function, under TYPE_CHECKING)."""

    def go(node: ast.AST, in_fn: bool, in_tc: bool) -> Iterator[
            tuple[ast.Import | ast.ImportFrom, bool, bool]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import | ast.ImportFrom):
                yield child, in_fn, in_tc
            fn = in_fn or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            yield from go(child, fn, in_tc or _type_checking(child))

    yield from go(tree, False, False)


def _targets(node: ast.Import | ast.ImportFrom, me: str, is_pkg: bool) -> list[str]:
    """The trackan modules an import loads (a name imported from a package that is one of its
    submodules counts as that submodule)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "trackan"]
    if node.level:
        base = me.split(".")
        base = base[: len(base) - node.level + (1 if is_pkg else 0)]
        mod = ".".join([*base, *([node.module] if node.module else [])])
    else:
        mod = node.module or ""
    if mod.split(".")[0] != "trackan":
        return []
    out = []
    for a in node.names:
        sub = f"{mod}.{a.name}"
        out.append(sub if _exists(sub) else mod)
    return out


def _exists(module: str) -> bool:
    p = PKG.parent.joinpath(*module.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def _imports() -> list[tuple[str, str, int, bool, bool, Path]]:
    """(importing module, imported module, line, inside a function, under TYPE_CHECKING, file)."""
    out = []
    for f in sorted(PKG.rglob("*.py")):
        me = _module_of(f)
        for node, in_fn, in_tc in _walk(ast.parse(f.read_text(encoding="utf-8"))):
            for target in _targets(node, me, f.name == "__init__.py"):
                out.append((me, target, node.lineno, in_fn, in_tc, f))
    return out


def test_every_part_has_its_rules() -> None:
    tops = {p.name.removesuffix(".py") for p in PKG.iterdir()
            if (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").is_file()))
            and p.name != "__init__.py"}
    assert tops == set(ALLOWED), sorted(tops ^ set(ALLOWED))


def test_each_part_imports_only_what_it_may() -> None:
    bad = []
    for me, other, line, *_ in _imports():
        a, b = _part(me), _part(other)
        if me == "trackan":
            continue  # the package's front door re-exports the public names
        if b == "__init__":
            bad.append(f"{me}:{line} imports the package root (import the defining module)")
        elif a != b and b not in ALLOWED[a]:
            bad.append(f"{me}:{line} imports {other}: {a} may import only "
                       f"{', '.join(sorted(ALLOWED[a] - BASE)) or 'the base'} (and the base)")
    assert not bad, "\n".join(bad)


def test_the_four_rules_the_layout_was_drawn_with() -> None:
    """The arrows that were once there: control reading logs, identification writing trackan's
    files, the orchestrator importing the comparison of runs, the page importing controllers."""
    arrows = {(_part(me), _part(o)) for me, o, *_ in _imports()}
    assert ("control", "io") not in arrows
    assert not any(o.startswith("trackan.analysis.files") for me, o, *_ in _imports()
                   if _part(me) == "identify")
    assert not any(me.startswith("trackan.analysis.analyse") and
                   o.startswith("trackan.analysis.compare") for me, o, *_ in _imports())
    assert not any(_part(me) == "report" and _part(o) in {"control", "engine", "io", "predict",
                                                          "identify"}
                   for me, o, *_ in _imports())


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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

    for v in list(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles() -> None:
    """No two modules import each other, directly or around a circle, counting imports inside
    functions (a cycle hidden in a function is still a cycle for a reader); a module that
    imports its own package's ``__init__`` closes a circle with it when the ``__init__``
    re-exports the module. The package's own front door (lazy public names) aside."""
    edges: dict[str, set[str]] = {}
    for me, other, _line, _fn, tc, _f in _imports():
        if tc or me == "trackan" or other in ("trackan", me):
            continue
        edges.setdefault(me, set()).add(other)
    assert not _cycles(edges), _cycles(edges)


def test_imports_inside_functions_say_why() -> None:
    bad = []
    for f in sorted(PKG.rglob("*.py")):
        lines = f.read_text(encoding="utf-8").splitlines()
        for node, in_fn, _tc in _walk(ast.parse("\n".join(lines))):
            if not in_fn:
                continue
            here = lines[node.lineno - 1]
            above = lines[node.lineno - 2] if node.lineno >= 2 else ""
            if "# lazy:" not in here and "# lazy:" not in above:
                bad.append(f"{f.relative_to(PKG.parent)}:{node.lineno}: {here.strip()}")
    assert not bad, ("imports inside functions without a '# lazy: <reason>' comment:\n"
                     + "\n".join(bad))


def _controller_names() -> set[str]:
    r = subprocess.run([sys.executable, "-c", "import json; from trackan.control import "
                        "CONTROLLERS; print(json.dumps(sorted(CONTROLLERS)))"],
                       capture_output=True, text=True, check=True, timeout=120)
    return set(json.loads(r.stdout))


def test_no_module_outside_control_compares_a_controller_name() -> None:
    names = _controller_names()
    bad = []
    for f in sorted(PKG.rglob("*.py")):
        if f.relative_to(PKG).parts[0] == "control":
            continue
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Compare):
                continue
            for side in (node.left, *node.comparators):
                consts = ([side] if isinstance(side, ast.Constant) else
                          list(side.elts) if isinstance(side, ast.Tuple | ast.List | ast.Set)
                          else [])
                if any(isinstance(c, ast.Constant) and c.value in names for c in consts):
                    bad.append(f"{f.relative_to(PKG.parent)}:{node.lineno}: "
                               f"{ast.unparse(node)}")
    assert not bad, "\n".join(bad)


_PROBE = """
import json, sys
import {mod}
print(json.dumps(sorted({{m.split(".")[1] for m in sys.modules if m.startswith("trackan.")}})))
"""


@pytest.mark.parametrize("mod", ["trackan.run", "trackan.model.drive", "trackan.io",
                                 "trackan.control", "trackan.engine", "trackan.identify",
                                 "trackan.predict", "trackan.analysis.analyse",
                                 "trackan.report", "trackan.batch", "trackan.cli"])
def test_a_fresh_interpreter_loads_no_part_it_may_not_import(mod: str) -> None:
    r = subprocess.run([sys.executable, "-c", _PROBE.format(mod=mod)], capture_output=True,
                       text=True, check=True, timeout=120)
    loaded = set(json.loads(r.stdout))
    me = _part(mod)
    reach = {me}  # what the part may load: its allowed parts and theirs
    while True:
        more = set().union(*(ALLOWED.get(p, frozenset()) for p in reach)) - reach
        if not more:
            break
        reach |= more
    extra = sorted(loaded - reach)
    assert not extra, f"importing {mod} loads {extra}"


def test_the_command_line_starts_without_the_library() -> None:
    """``trackan --help`` must answer before numpy and pandas would have loaded: the commands'
    modules import the library when a command runs (their ``# lazy:`` imports)."""
    r = subprocess.run([sys.executable, "-c", "import sys, trackan.cli; print(sorted(m for m in "
                        "('numpy', 'pandas', 'numba', 'scipy') if m in sys.modules))"],
                       capture_output=True, text=True, check=True, timeout=120)
    assert r.stdout.strip() == "[]", r.stdout
