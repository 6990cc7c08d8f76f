"""The flow runs one way: a module imports only from its own layer or below (ARCHITECTURE.md).

Two checks: every ``import`` statement of the package, at module level or inside a function
(read from the source, so a lazy import cannot hide an upward arrow), names a layer at or below
its own, and declared siblings (model | io, engine | identify) never import each other; and
importing each layer in a fresh interpreter pulls in no module of a higher layer.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "trackan"

#: top-level module or subpackage → layer (0 = the data model at the bottom)
LAYERS: dict[str, int] = {
    "errors": 0, "_version": 0, "_toml": 0, "_text": 0, "_atomic": 0, "_numba": 0, "run": 0,
    "metrics": 0,
    "model": 1, "io": 1,
    "control": 2, "files": 2,
    "engine": 3, "identify": 3,
    "pipeline": 4, "tune": 4, "simulate": 4, "compare": 4, "predict": 4, "calibrate": 4,
    "batch": 5, "report": 5, "compare_report": 5,
    "cli": 6, "__main__": 6,
}
SIBLINGS = [{"model", "io"}, {"engine", "identify"}]


def _top(module: str) -> str:
    return module.split(".")[1]


def _imports() -> list[tuple[str, str, int]]:
    """(importing top-level name, imported top-level name, line) for every import of the
    package, the package's own ``__init__`` (lazy public names) aside."""
    out = []
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG)
        if rel == Path("__init__.py"):
            continue
        me = rel.parts[0].removesuffix(".py")
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for n in names:
                if n.startswith("trackan.") and _top(n) != me:
                    out.append((me, _top(n), node.lineno))
                elif n == "trackan":
                    out.append((me, "__init__", node.lineno))
    return out


def test_every_module_has_a_layer() -> None:
    tops = {p.name.removesuffix(".py") for p in PKG.iterdir()
            if (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").is_file()))
            and p.name != "__init__.py"}
    assert tops == set(LAYERS), sorted(tops ^ set(LAYERS))


def test_imports_point_down() -> None:
    bad = []
    for me, other, line in _imports():
        if other == "__init__":
            bad.append(f"{me}:{line} imports the package root (use the defining module)")
        elif LAYERS[other] > LAYERS[me]:
            bad.append(f"{me} (layer {LAYERS[me]}):{line} imports {other} (layer "
                       f"{LAYERS[other]})")
        elif any({me, other} == s for s in SIBLINGS):
            bad.append(f"{me}:{line} imports its sibling {other}")
    assert not bad, "\n".join(bad)


_PROBE = """
import json, sys
import {mod}
print(json.dumps(sorted({{m.split(".")[1] for m in sys.modules if m.startswith("trackan.")}})))
"""


@pytest.mark.parametrize("mod", ["trackan.run", "trackan.model.drive", "trackan.io",
                                 "trackan.control", "trackan.engine", "trackan.identify",
                                 "trackan.pipeline", "trackan.report", "trackan.batch",
                                 "trackan.cli"])
def test_a_fresh_interpreter_pulls_in_no_higher_layer(mod: str) -> None:
    r = subprocess.run([sys.executable, "-c", _PROBE.format(mod=mod)], capture_output=True,
                       text=True, check=True, timeout=120)
    loaded = json.loads(r.stdout)
    me = LAYERS[mod.split(".")[1]]
    higher = [m for m in loaded if LAYERS.get(m, -1) > me]
    assert not higher, f"importing {mod} loads {higher}"
    sib = [m for m in loaded if any({mod.split('.')[1], m} == s for s in SIBLINGS)]
    assert not sib, f"importing {mod} loads its sibling {sib}"
