"""Writing a file atomically, with the permissions a new file normally gets: the one way
quadfmu (reports, sweeps, the SSP) puts a file in place. The write itself is the build's
(quadfmu_build.files, installed with the wheel), since the build never imports quadfmu."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from quadfmu.errors import FileWriteError
from quadfmu_build import files as _build_files


def make_directory(path: str | Path) -> Path:
    """path made (with its parents) if missing, for writing into; FileWriteError naming it
    if it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FileWriteError(path, exc) from exc
    return path


def write_text_atomically(path: str | Path, text: str) -> Path:
    """Writes text (UTF-8, newlines as \\n) to path with atomic_write."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8", newline="\n"))


def atomic_write(path: str | Path, write: Callable[[Path], object], *,
                 executable: bool = False) -> Path:
    """The build's atomic write (quadfmu_build.files.atomic_write: write(tmp) beside `path`,
    then os.replace, with the umask's mode, never mkstemp's 0600), raising quadfmu's
    FileWriteError naming `path` when the file cannot be written."""
    return _build_files.atomic_write(path, write, executable=executable, error=FileWriteError)
