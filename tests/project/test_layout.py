"""The package's layout: every module path the docs name still imports (as the one module
object, through quadfmu's alias table), and quadfmu/'s imports run only downwards, with no
circle, through the floors errors/files/checks < model < fmu, batch < control < report,
sweep, sitl < cli."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import quadfmu

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "quadfmu"

# ---- the documented paths ------------------------------------------------------------------

DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
             *sorted((ROOT / "examples").rglob("*.py"))]
DOTTED = re.compile(r"\bquadfmu(?:\.[A-Za-z_][A-Za-z0-9_]*)+")
FROM_IMPORT = re.compile(r"^\s*from (quadfmu(?:\.\w+)*) import \(?([\w ,]+)", re.M)
# Imports that need an optional extra (a skip, not a failure, where it is not installed).
EXTRAS = {"gymnasium", "viser", "rerun", "pyssp_standard", "libcosimpy", "lxml", "scipy",
          "matplotlib", "pyarrow"}


def _documented() -> tuple[set[str], set[tuple[str, str]]]:
    dotted, imported = set(), set()
    for path in DOCUMENTS:
        text = path.read_text(encoding="utf-8")
        dotted.update(m.rstrip(".") for m in DOTTED.findall(text))
        for module, names in FROM_IMPORT.findall(text):
            imported.update((module, n.split(" as ")[0].strip())
                            for n in names.split(",") if n.strip())
    return dotted, imported


DOTTED_PATHS, FROM_IMPORTS = _documented()


def _import(name: str):
    try:
        module = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in EXTRAS:
            pytest.skip(f"{name} needs {exc.name}, an optional extra")
        raise
    # From this checkout: another install of quadfmu on the path (an editable one of another
    # tree) would otherwise answer for a path this tree has lost.
    assert Path(module.__file__).resolve().is_relative_to(ROOT), (name, module.__file__)
    return module


def _resolve(dotted: str):
    """The object a dotted path names: its longest importable module prefix, then
    attributes."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        module_name = ".".join(parts[:k])
        try:
            spec = importlib.util.find_spec(module_name)
        except ModuleNotFoundError:
            spec = None
        if spec is not None:
            value = _import(module_name)
            for attribute in parts[k:]:
                value = getattr(value, attribute)
            return value
    raise AssertionError(f"{dotted}: no module of it imports")


def test_the_docs_name_paths_this_test_reads():
    # A regex that stopped matching would pass every test below vacuously.
    assert {"quadfmu.reference", "quadfmu.simulate", "quadfmu.control"} <= DOTTED_PATHS
    assert ("quadfmu.control", "LQR") in FROM_IMPORTS


@pytest.mark.parametrize("dotted", sorted(DOTTED_PATHS))
def test_every_documented_path_imports(dotted):
    _resolve(dotted)


@pytest.mark.parametrize(("module", "name"), sorted(FROM_IMPORTS))
def test_every_documented_from_import_works(module, name):
    assert hasattr(_import(module), name) or importlib.util.find_spec(f"{module}.{name}")


@pytest.mark.parametrize(("old", "new"), sorted(quadfmu._MOVED.items()))
def test_an_old_path_is_the_moved_module_itself(old, new):
    moved = _import(old)
    assert moved is importlib.import_module(new) is sys.modules[old]
    assert moved.__name__ == new and moved.__spec__.name == new  # its own identity kept
    parent, _, leaf = old.rpartition(".")
    assert getattr(sys.modules[parent], leaf) is moved


def test_an_old_path_has_no_file_of_its_own():
    # A shim file at an old path would be a second home; the table is the only one.
    for old, new in quadfmu._MOVED.items():
        assert not _is_module(old) and _is_module(new), (old, new)


def test_python_dash_m_runs_a_moved_module_through_its_old_path():
    # runpy asks the alias's loader for the code: the calibration's argparse answers.
    run = subprocess.run([sys.executable, "-m", "quadfmu.calibration", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "usage: python -m quadfmu.calibration" in run.stdout and "--write" in run.stdout


# ---- the floors ----------------------------------------------------------------------------

# Lowest first. "X" is the module X alone, "X.*" every module under X, "X.**" both: the
# package's own module quadfmu.fmu (where the build put the FMUs and the variable table)
# sits below the model, whose parameter sets read their rows from that table.
FLOORS = [
    ("quadfmu", "quadfmu._checkout_viewer", "quadfmu.errors", "quadfmu.files", "quadfmu.checks"),
    ("quadfmu.fmu",),
    ("quadfmu.model.**",),
    ("quadfmu.fmu.*", "quadfmu.batch.**"),
    ("quadfmu.control.**",),
    ("quadfmu.report.**", "quadfmu.sweep.**", "quadfmu.sitl.**"),
    ("quadfmu.cli.**", "quadfmu.extras", "quadfmu.__main__"),
]
# Upward imports known and accepted (none today; an entry that no longer imports fails).
PENDING: set[tuple[str, str]] = set()


def _on(module: str, pattern: str) -> bool:
    if pattern.endswith(".**"):
        return module == pattern[:-3] or module.startswith(pattern[:-2])
    if pattern.endswith(".*"):
        return module.startswith(pattern[:-1])
    return module == pattern


def _floor(module: str) -> int:
    floors = [k for k, patterns in enumerate(FLOORS) for p in patterns if _on(module, p)]
    assert len(floors) == 1, f"{module} is on floors {floors}: FLOORS must place it once"
    return floors[0]


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    relative = Path(*name.split(".")[1:]) if "." in name else Path()
    return (PACKAGE / relative).with_suffix(".py").is_file() or \
        (PACKAGE / relative / "__init__.py").is_file()


def _imports(path: Path) -> set[str]:
    """The quadfmu modules a file imports, at the top or inside a function alike."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "quadfmu")
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.split(".")[0] == "quadfmu":
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if _is_module(sub) else node.module)
    return {quadfmu._MOVED.get(name, name) for name in found}


GRAPH = {_module_name(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def test_the_graph_has_the_modules_and_their_imports():
    assert GRAPH["quadfmu.model.linearization"] >= {"quadfmu.model.vehicle"}
    assert "quadfmu.fmu.simulation" in GRAPH["quadfmu.report.report"]


def test_the_pending_exceptions_are_still_imports():
    stale = [edge for edge in PENDING if edge[1] not in GRAPH.get(edge[0], ())]
    assert not stale, f"{stale} no longer import: drop them from PENDING"


def test_no_module_imports_a_higher_floor():
    upward = sorted(f"{a} (floor {_floor(a)}) imports {b} (floor {_floor(b)})"
                    for a, targets in GRAPH.items() for b in targets
                    if _floor(b) > _floor(a) and (a, b) not in PENDING)
    assert not upward, "\n".join(upward)


def test_no_import_circle():
    edges = {a: {b for b in targets if b in GRAPH and (a, b) not in PENDING and a != b}
             for a, targets in GRAPH.items()}
    state: dict[str, int] = {}  # 1 on the path being walked, 2 done

    def walk(node, path):
        state[node] = 1
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join(
                    [*path[path.index(nxt):], nxt]))
            if nxt not in state:
                walk(nxt, [*path, nxt])
        state[node] = 2

    for module in sorted(edges):
        if module not in state:
            walk(module, [module])
