"""One error hierarchy: every error class quadfmu and its viewer define derives from
QuadFMUError (quadfmu.errors says so), so that `except QuadFMUError` catches a failed build
as it catches a bad option; and each keeps the builtin base callers catch today."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import pytest

import quadfmu
import quadfmu.viewer as viewer
from quadfmu import errors


def _modules():
    for package in (quadfmu, viewer):
        yield package.__name__
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            if not info.name.endswith("__main__"):  # runs a command when imported
                yield info.name


def _exception_classes():
    """Every exception class defined in a module of quadfmu/ or viewer/ (not imported)."""
    found = {}
    for name in _modules():
        module = importlib.import_module(name)
        for cls in vars(module).values():
            if inspect.isclass(cls) and issubclass(cls, BaseException) \
                    and cls.__module__ == module.__name__:
                found[f"{cls.__module__}.{cls.__qualname__}"] = cls
    return found


def test_every_error_class_derives_from_quadfmuerror():
    classes = _exception_classes()
    # The scan sees the classes (a broken walk would pass vacuously): the sweep's own are
    # defined outside errors.py, as the plan allows.
    assert {"quadfmu.errors.FMUBuildError", "quadfmu.sweep.errors.SweepError"} <= set(classes)
    # A KeyboardInterrupt is not an error: `except Exception` must not catch an interrupted
    # sweep, so SweepInterrupted stays outside the hierarchy, as Ctrl-C itself is.
    strays = [name for name, cls in classes.items()
              if not issubclass(cls, (errors.QuadFMUError, KeyboardInterrupt))]
    assert strays == []


def test_error_classes_have_one_home():
    """Defined in quadfmu/errors.py (or the sweep's own errors module), nowhere else."""
    homes = {cls.__module__ for cls in _exception_classes().values()}
    assert homes <= {"quadfmu.errors", "quadfmu.sweep.errors"}


# (where it was importable before issue 22, its name, the builtin a caller may catch)
MOVED = [
    ("quadfmu.fmu", "FMUBuildError", RuntimeError),
    ("quadfmu.fmu", "FMUFileError", ValueError),
    ("quadfmu.fmu", "ArtefactNotFoundError", LookupError),
    ("quadfmu.batch", "BatchLibraryError", RuntimeError),
    ("quadfmu.files", "FileWriteError", OSError),
    ("quadfmu.extras", "ExtraMissingError", RuntimeError),
    ("quadfmu.sitl.protocol", "MalformedPacketError", ValueError),
    ("quadfmu.cli", "UsageError", ValueError),
    ("viewer.trajectory", "TrajectoryError", ValueError),
    ("quadfmu", "FMUBuildError", RuntimeError),
]


@pytest.mark.parametrize(("module", "name", "builtin"), MOVED,
                         ids=[f"{m}.{n}" for m, n, _ in MOVED])
def test_a_moved_error_is_still_importable_where_it_was_and_keeps_its_builtin_base(
        module, name, builtin):
    cls = getattr(importlib.import_module(module), name)
    assert cls is getattr(errors, name)
    assert issubclass(cls, errors.QuadFMUError) and issubclass(cls, builtin)


def test_a_failed_build_is_caught_as_a_quadfmu_error(tmp_path):
    from quadfmu import fmu

    with pytest.raises(errors.QuadFMUError, match="no-such-compiler"):
        fmu.build(tmp_path / "Quadcopter.fmu", cc=str(tmp_path / "no-such-compiler"))
    assert not (tmp_path / "Quadcopter.fmu").exists()


def test_a_file_write_error_still_names_the_file_and_is_an_oserror(tmp_path):
    from quadfmu.files import atomic_write

    target = tmp_path / "missing-folder" / "out.txt"
    with pytest.raises(OSError) as raised:
        atomic_write(target, lambda tmp: tmp.write_text("x"))
    assert isinstance(raised.value, errors.FileWriteError)
    assert str(raised.value).startswith(f"cannot write {target}: ")
    assert raised.value.filename == str(target)


def test_errors_imports_nothing_of_quadfmu():
    """The lowest floor: every module may import it, so it imports none of them (the build's
    file error, which quadfmu's FileWriteError extends, is below the package)."""
    tree = ast.parse(Path(errors.__file__).read_text(encoding="utf-8"))
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module or "." for n in ast.walk(tree)
                 if isinstance(n, ast.ImportFrom) and not n.level}
    imported |= {"." for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level}
    assert not {m for m in imported if m == "." or m.split(".")[0] == "quadfmu"}, imported


def test_the_command_keeps_a_failed_builds_compiler_output(tmp_path, capsys):
    # FMUBuildError is a QuadFMUError now; the command must still print the compiler's
    # lines under the one-line summary rather than fold them into that line.
    from quadfmu.cli import main

    compiler = tmp_path / "badcc"
    compiler.write_text('#!/bin/sh\necho "quad.c:1: error: first complaint" >&2\n'
                        'echo "quad.c:2: error: second complaint" >&2\nexit 1\n')
    compiler.chmod(0o755)
    out = tmp_path / "Quadcopter.fmu"
    assert main(["build", "--quiet", "--output", str(out), "--cc", str(compiler)]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "quadfmu: error: compilation failed:"
    assert lines[-2:] == ["  quad.c:1: error: first complaint",
                          "  quad.c:2: error: second complaint"]
    assert not out.exists()
