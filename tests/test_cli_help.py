"""The help of every command, word for word: the CLI's text is part of its interface (issue
22 moved the commands into one module each and kept what they print). The snapshots in
tests/data/cli_help/ were recorded from the CLI before that move, with COLUMNS=80."""

from __future__ import annotations

import contextlib
import difflib
import io
from pathlib import Path

import pytest

SNAPSHOTS = Path(__file__).parent / "data" / "cli_help"
COMMANDS = ("build", "fmu-path", "simulate", "system", "paper", "info", "endurance", "sweep",
            "view", "sitl")


def _main(entry: str):
    if entry == "quadfmu":
        from quadfmu.cli import main
    elif entry == "viewer":
        from viewer.cli import main
    else:
        from quadfmu.sweep.cli import main
    return main


# (snapshot file, entry point, argv)
CASES = [("quadfmu.txt", "quadfmu", ["--help"]),
         *((f"quadfmu-{c}.txt", "quadfmu", [c, "--help"]) for c in COMMANDS),
         ("python-m-viewer.txt", "viewer", ["--help"]),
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
