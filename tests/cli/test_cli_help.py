"""The help of every command, word for word: the CLI's text is part of its interface (issue
22 moved the commands into one module each and kept what they print). The snapshots in
tests/data/cli_help/ were recorded from the CLI before that move, with COLUMNS=80."""

from __future__ import annotations

import contextlib
import difflib
import io
from pathlib import Path

import pytest

SNAPSHOTS = Path(__file__).parents[1] / "data" / "cli_help"
COMMANDS = ("build", "fmu-path", "simulate", "system", "paper", "info", "endurance", "sweep",
            "view", "sitl")


def _main(entry: str):
    if entry == "quadfmu":
        from quadfmu.cli import main
    elif entry == "viewer":
        from quadfmu.viewer.cli import main
    else:
        from quadfmu.sweep.cli import main
    return main


# (snapshot file, entry point, argv)
CASES = [("quadfmu.txt", "quadfmu", ["--help"]),
         *((f"quadfmu-{c}.txt", "quadfmu", [c, "--help"]) for c in COMMANDS),
         ("python-m-quadfmu.viewer.txt", "viewer", ["--help"]),
         ("python-m-quadfmu.sweep.txt", "sweep", ["--help"])]


def help_text(entry: str, argv: list[str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as stopped:
        _main(entry)(argv)
    assert stopped.value.code == 0
    return out.getvalue()


@pytest.mark.parametrize(("snapshot", "entry", "argv"), CASES, ids=[c[0] for c in CASES])
def test_the_help_is_the_recorded_one(monkeypatch, snapshot, entry, argv):
    pytest.importorskip("viser", reason="view's options come from the viewer extra")
    pytest.importorskip("pandas", reason="sweep's options come from the sweep extra")
    monkeypatch.setenv("COLUMNS", "80")  # argparse wraps to the terminal's width
    expected = (SNAPSHOTS / snapshot).read_text(encoding="utf-8")
    got = help_text(entry, argv)
    assert got == expected, "".join(difflib.unified_diff(
        expected.splitlines(True), got.splitlines(True), snapshot, "now"))


def _cli_imports(path: Path) -> set[str]:
    """The quadfmu.cli modules a file imports, anywhere in its code."""
    import ast

    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names if node.module == "quadfmu"}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
    return {name for name in found if name.split(".")[:2] == ["quadfmu", "cli"]}


def test_every_command_is_registered_one_way_and_imports_only_the_shared_modules():
    import importlib

    from quadfmu.cli import COMMANDS

    assert [c.name for c in COMMANDS] == list(COMMANDS_LISTED)
    shared = {"quadfmu.cli.options", "quadfmu.cli.output"}
    for command in COMMANDS:
        module = importlib.import_module(command.module)
        assert callable(module.add_parser), command
        # No circle: a command imports the shared modules, never quadfmu.cli (whose main
        # imports the commands) nor another command.
        assert _cli_imports(Path(module.__file__)) <= shared, command.module
    # and the shared modules import no command: options nothing of quadfmu.cli at all.
    options, output = (Path(importlib.import_module(n).__file__) for n in sorted(shared))
    assert _cli_imports(options) == set()
    assert _cli_imports(output) == {"quadfmu.cli.options"}


def test_no_module_of_the_cli_is_over_500_lines():
    import quadfmu.cli

    lengths = {p.name: len(p.read_text(encoding="utf-8").splitlines())
               for p in Path(quadfmu.cli.__file__).parent.glob("*.py")}
    assert len(lengths) >= len(COMMANDS_LISTED) and max(lengths.values()) <= 500, lengths


COMMANDS_LISTED = COMMANDS  # the order `quadfmu --help` lists them in (the snapshot)


def test_sitl_view_reaches_the_viewer_through_the_shared_helper():
    # Before issue 22 sitl imported cli's private _import_viewer and called it without
    # needed_by: `quadfmu sitl --view` ended in a TypeError ("internal error").
    pytest.importorskip("viser", reason="the viewer extra")
    from quadfmu.cli import sitl as command

    assert command._viewer().__name__ == "quadfmu.viewer.sitl_view"
