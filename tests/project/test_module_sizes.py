"""The house rule of STYLE.md and issue 22: no Python module of the package, the viewer or the
build (and of the benchmarks, the commands docs/benchmarks.md names) over 500 lines, no C file
(source or header) of fmu_src/ over 700, so that each reads as one concept."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LIMITS = {"quadfmu": (("*.py",), 500), "viewer": (("*.py",), 500),
          "quadfmu_build": (("*.py",), 500), "benchmarks": (("*.py",), 500),
          "fmu_src": (("*.c", "*.h"), 700)}


def lines(path: Path) -> int:
    with open(path, encoding="utf-8") as f:
        return sum(1 for _ in f)


def over_the_limit() -> list[str]:
    found = []
    for folder, (patterns, limit) in LIMITS.items():
        for path in sorted(p for pattern in patterns for p in (ROOT / folder).rglob(pattern)):
            if (n := lines(path)) > limit:
                found.append(f"{path.relative_to(ROOT)}: {n} lines > {limit}")
    return found


def test_the_size_check_sees_the_sources():
    # Not vacuous: the folders are there and hold the files the limits are about.
    assert sum(1 for _ in (ROOT / "quadfmu").rglob("*.py")) > 10
    assert sum(1 for _ in (ROOT / "fmu_src").rglob("*.c")) > 3
    assert (ROOT / "benchmarks" / "run.py").is_file()


def test_no_module_is_over_its_size_limit():
    assert over_the_limit() == []
