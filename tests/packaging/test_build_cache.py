"""quadfmu_build.build_cache: a library is copied from the cache only when every input of its
compile is the same, and then it is the compile's bytes."""

from __future__ import annotations

import hashlib
import os
import subprocess
import time
from pathlib import Path

import pytest

from quadfmu import fmu as fmu_module
from quadfmu_build.build_cache import ENV, cached_build, prune

COMPILE = ["cc", "-O2", "-c", "x.c", "-o"]


class Compiler:
    """Stands in for a compile: writes its product (what the sources say, and the command)
    and counts the calls."""

    def __init__(self, product: Path) -> None:
        self.product, self.calls = product, 0

    def __call__(self, cmd: list[str]) -> None:
        self.calls += 1
        sources = (self.product.parent.parent / "src" / "x.c").read_bytes()
        self.product.write_bytes(sources + " ".join(cmd[:-1]).encode())


def build(where: Path, source: bytes = b"int x;", flags: tuple[str, ...] = ()) -> Compiler:
    """One compile in a scratch folder of its own (src/, out/), as the build makes them."""
    (where / "src").mkdir(parents=True)
    (where / "out").mkdir()
    (where / "src" / "x.c").write_bytes(source)
    product = where / "out" / "x.o"
    compiler = Compiler(product)
    cached_build([[*COMPILE[:2], *flags, *COMPILE[2:], str(product)]], where / "src", product,
                 compiler)
    return compiler


def headers(where: Path, text: bytes = b"#define N 1") -> Path:
    """A folder of headers (as fmpy's c-code is) that a compile includes from by its path."""
    where.mkdir(parents=True)
    (where / "n.h").write_bytes(text)
    return where


def kept_files(cache: Path) -> list[Path]:
    """The libraries the cache keeps (not its lock files)."""
    return sorted(p for p in cache.iterdir() if p.is_file())


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv(ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_the_same_inputs_in_other_scratch_folders_are_copied_not_compiled(tmp_path, cache):
    first = build(tmp_path / "a")
    again = build(tmp_path / "b")
    assert (first.calls, again.calls) == (1, 0)
    assert again.product.read_bytes() == first.product.read_bytes()
    assert len(kept_files(cache)) == 1


@pytest.mark.parametrize("change", ["source", "flag"])
def test_a_changed_source_or_flag_compiles_again(tmp_path, cache, change):
    build(tmp_path / "a")
    other = build(tmp_path / "b", source=b"int y;") if change == "source" else \
        build(tmp_path / "b", flags=("-DX=1",))
    assert other.calls == 1
    assert len(kept_files(cache)) == 2


def test_two_builds_of_one_library_at_once_compile_it_once(tmp_path, cache):
    """The suite's workers build the same platform libraries at the same time: the second
    waits for the first's compile and copies its product."""
    import threading
    import time

    started = threading.Event()

    class Slow(Compiler):
        def __call__(self, cmd):
            started.set()
            time.sleep(0.5)
            super().__call__(cmd)

    compilers = {}

    def build_in(name):
        where = tmp_path / name
        (where / "src").mkdir(parents=True)
        (where / "out").mkdir()
        (where / "src" / "x.c").write_bytes(b"int x;")
        product = where / "out" / "x.o"
        compilers[name] = Slow(product)
        cached_build([[*COMPILE, str(product)]], where / "src", product, compilers[name])

    first = threading.Thread(target=build_in, args=("a",))
    first.start()
    assert started.wait(30)  # the first is compiling
    build_in("b")
    first.join()
    assert (compilers["a"].calls, compilers["b"].calls) == (1, 0)
    assert compilers["b"].product.read_bytes() == compilers["a"].product.read_bytes()
    assert len(kept_files(cache)) == 1


def test_the_same_headers_elsewhere_are_the_same_input_and_changed_ones_are_not(tmp_path,
                                                                              cache):
    """A fresh clone has its own venv, so fmpy's headers sit at another path: by content
    they are the same input; a changed header compiles again."""
    first = build(tmp_path / "a", flags=("-I", str(headers(tmp_path / "venv1"))))
    moved = build(tmp_path / "b", flags=("-I", str(headers(tmp_path / "venv2"))))
    edited = build(tmp_path / "c", flags=("-I", str(headers(tmp_path / "venv3", b"#define N 2"))))
    assert (first.calls, moved.calls, edited.calls) == (1, 0, 1)
    assert len(kept_files(cache)) == 2


def test_prune_removes_what_no_build_used_for_its_days_and_keeps_what_one_did(tmp_path, cache):
    build(tmp_path / "a", source=b"int x;")
    build(tmp_path / "b", source=b"int y;")
    month_ago = time.time() - 31 * 86400
    for kept in kept_files(cache):
        os.utime(kept, (month_ago, month_ago))
    assert build(tmp_path / "c", source=b"int x;").calls == 0  # a use marks it used
    assert prune(cache, days=30) == 1
    (left,) = kept_files(cache)
    assert left.read_bytes().startswith(b"int x;")
    assert prune(tmp_path / "no such folder") == 0


def test_without_the_variable_everything_compiles(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert (build(tmp_path / "a").calls, build(tmp_path / "b").calls) == (1, 1)


def test_a_failed_compile_keeps_nothing(tmp_path, cache):
    def fails(cmd):
        raise RuntimeError("compilation failed")

    (tmp_path / "src").mkdir()
    with pytest.raises(RuntimeError):
        cached_build([["cc", "x.c"]], tmp_path / "src", tmp_path / "x.o", fails)
    assert not cache.exists() or not kept_files(cache)


def test_an_fmu_built_from_the_cache_is_the_compiled_one_byte_for_byte(tmp_path, cache,
                                                                       monkeypatch):
    compiled = fmu_module.build(tmp_path / "compiled.fmu")
    kept = kept_files(cache)
    assert kept, "the build kept its library"

    def no_compiler(cmd, **kwargs):
        raise AssertionError(f"compiled again: {cmd}")

    # The second build runs no command at all (the compiler's version is read once).
    monkeypatch.setattr(subprocess, "run", no_compiler)
    again = fmu_module.build(tmp_path / "again.fmu")
    assert kept_files(cache) == kept
    assert hashlib.sha256(again.read_bytes()).digest() == \
        hashlib.sha256(compiled.read_bytes()).digest()
