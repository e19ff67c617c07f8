"""Writing a file atomically, with the permissions a new file normally gets: the one way
quadfmu (the build, sweeps) puts a file in place. The write itself is the build package's
(fmu_build.files, installed with the wheel), since the build never imports quadfmu; this
module is its name in the package."""

from __future__ import annotations

from pathlib import Path

from fmu_build.files import FileWriteError, atomic_write

__all__ = ["FileWriteError", "atomic_write", "make_directory"]


def make_directory(path: str | Path) -> Path:
    """path made (with its parents) if missing, for writing into; FileWriteError naming it
    if it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FileWriteError(path, exc) from exc
    return path
