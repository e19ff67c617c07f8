"""Writing a file atomically, with the permissions a new file normally gets: the one way the
build and quadfmu (which re-exports it as quadfmu.files) put a file in place. It lives here,
in the lower layer, because the build never imports quadfmu; standard library only."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Callable
from pathlib import Path


class FileWriteError(OSError):
    """A file could not be written (no such folder, no permission, no space): the message
    names the file the caller asked for, never the temporary one beside it. An OSError, so
    that code catching those still does; the quadfmu command exits with 1 on it."""

    def __init__(self, path: str | Path, cause: OSError):
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def atomic_write(path: str | Path, write: Callable[[Path], object], *,
                 executable: bool = False, error: type[FileWriteError] = FileWriteError) -> Path:
    """Calls write(tmp) for a temporary file next to `path`, then moves it onto `path` with
    os.replace: a reader sees the old file or the whole new one, never a part. If write
    raises (or the process is interrupted), the temporary file is removed.

    The file gets the mode a new file gets under the user's umask (0644 under umask 022;
    0755 if executable), not mkstemp's 0600: another user, or a co-simulation tool running
    as one, can read what quadfmu writes. `write` must write into the existing file (open
    it with "w", as pathlib, zipfile, shutil.copyfile and pyarrow do), which keeps its mode.

    A failure to create, write or move the file raises `error` (FileWriteError or the
    package's subclass of it) naming `path`; an OSError of `write` about another file (a
    source it copies) passes through as it is.
    """
    path = Path(path)
    # The leading dot hides the temporary file from the sweep's chunk scan and pyarrow.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        # O_EXCL: a fresh file, created with the umask applied to 0666 (0777).
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL,
                         0o777 if executable else 0o666))
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError) and not isinstance(exc, FileWriteError) and \
                exc.filename in (None, str(tmp), str(path)):
            raise error(path, exc) from exc
        raise
    with contextlib.suppress(OSError):  # not every platform can open a directory
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return path
