"""Compiled libraries kept by their inputs, for builds that repeat: with QUADFMU_BUILD_CACHE
naming a folder, a library whose every input is that of one built before is copied from
there instead of compiled again. Unset, the default, nothing is kept.

The key is everything the compiler reads: its commands, with the scratch folders' paths
taken out (``-ffile-prefix-map`` keeps them out of the binary, so the bytes do not depend
on them); every file in the folder it runs in; every file of each absolute folder it
includes from, by content and not by where it is (fmpy's headers in another venv are the
same headers); and the compiler's version. The builds are byte for byte reproducible
(tests/packaging check it with the cache off), so a kept library is the one a compile would
write. The suite keeps its libraries in the user's cache from one run to the next
(tests/conftest.py), pruned of those unused for PRUNE_DAYS.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from quadfmu_build.files import atomic_write

ENV = "QUADFMU_BUILD_CACHE"
LOCKS = ".locks"  # a lock file per library being built, in the cache folder
PRUNE_DAYS = 30


def cached_build(commands: Sequence[Sequence[str]], cwd: Path, product: Path,
                 run: Callable[[list[str]], None]) -> None:
    """Runs commands (each through run) in cwd, which write product; or, with the cache
    on and the same inputs seen before, copies the product they wrote then."""
    folder = os.environ.get(ENV)
    if not folder:
        for cmd in commands:
            run(list(cmd))
        return
    key = _key(commands, Path(cwd), Path(product))
    kept = Path(folder) / f"{key}{Path(product).suffix}"
    with _only_builder(Path(folder) / LOCKS / key):
        if kept.is_file():  # built before, or by another process while this one waited
            shutil.copyfile(kept, product)
            os.utime(kept)  # used: prune keeps it
            return
        for cmd in commands:
            run(list(cmd))
        atomic_write(kept, lambda tmp: shutil.copyfile(product, tmp))


@contextlib.contextmanager
def _only_builder(lock: Path) -> Iterator[None]:
    """Holds an exclusive lock on the file `lock` (where the platform has flock) while the
    body runs: a second build of the same library waits for the first and copies its product,
    where both compiled it (the suite's two workers built the same platform libraries at
    once). The lock goes with its process, so a build killed midway leaves none held."""
    lock.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # Windows: no lock, at worst the same compile twice
        yield
        return
    with open(lock, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _key(commands: Sequence[Sequence[str]], cwd: Path, product: Path) -> str:
    includes = sorted({arg for cmd in commands for arg in cmd
                       if os.path.isabs(arg) and os.path.isdir(arg)})
    places = {str(cwd): "<cwd>", str(product.parent): "<out>", sys.executable: "<python>",
              **{d: f"<include {k}>" for k, d in enumerate(includes)}}
    normal = [[_without(arg, places) for arg in cmd] for cmd in commands]
    inputs = {"commands": normal, "cwd": _tree(cwd),
              "includes": [_tree(Path(d)) for d in includes],
              "compilers": sorted({_compiler(cmd) for cmd in commands})}
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def prune(folder: Path, days: float = PRUNE_DAYS) -> int:
    """Removes the libraries kept in folder that no build has used for `days`; returns how
    many went. Each goes under its lock, so never while a build copies it; one asked for
    again is compiled again. (The empty lock files stay: removing one a build has open would
    let a second build take a lock of its own beside it.)"""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    cutoff = time.time() - days * 86400
    gone = 0
    for kept in [p for p in folder.iterdir() if p.is_file()]:
        if kept.stat().st_mtime >= cutoff:
            continue
        with _only_builder(folder / LOCKS / kept.stem):  # not while a build copies it
            if kept.is_file() and kept.stat().st_mtime < cutoff:
                kept.unlink()
                gone += 1
    return gone


def _without(arg: str, places: dict[str, str]) -> str:
    for path, name in sorted(places.items(), key=lambda item: -len(item[0])):
        arg = arg.replace(path, name)
    return arg


def _tree(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _compiler(cmd: Sequence[str]) -> str:
    if cmd[0] == sys.executable and list(cmd[1:3]) == ["-m", "ziglang"]:
        return "ziglang " + importlib.metadata.version("ziglang")
    return _host_compiler(cmd[0])


@functools.cache
def _host_compiler(cc: str) -> str:
    path = shutil.which(cc) or cc
    version = subprocess.run([path, "--version"], capture_output=True, text=True).stdout
    return f"{os.path.realpath(path)} {version}"

