"""fmu_src/core/quad_math.h: atan2, sin, cos and hypot of our own, which the FMUs and the batch
library use instead of the C runtime's so that Windows (wine's UCRT) and Linux (glibc) give the
same bits. Checked against mpmath at 200 bits on seeded random and adversarial arguments, and
built for Windows and run under wine against the Linux build.

    python tests/core/test_quad_math.py [N]          # the accuracy table, N arguments per set
    python tests/core/test_quad_math.py --libm [N]   # how often glibc and wine's own differ"""
from __future__ import annotations

import ctypes
import math
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from harness import require, run, windows_executable, wine_command, wine_env

mpmath = pytest.importorskip("mpmath")
import quad_math_tables  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
HEADER = ROOT / "fmu_src" / "core" / "quad_math.h"
LIBRARY_SOURCE = ROOT / "tests" / "c" / "quad_math_lib.c"
BITS_SOURCE = ROOT / "tests" / "c" / "quad_math_bits.c"
# The FMU's arithmetic: IEEE double, no contraction into fused multiply-adds.
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-ffp-contract=off",
          "-I", str(ROOT / "fmu_src" / "core")]
PREC = 200
INF, NAN = math.inf, math.nan


def build_library(out: Path, extra_flags: tuple[str, ...] = ()) -> ctypes.CDLL:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is required to build the FMU and its tests"
    subprocess.run([cc, *CFLAGS, *extra_flags, "-fPIC", "-shared", str(LIBRARY_SOURCE), "-o",
                    str(out), "-lm"], check=True, capture_output=True, text=True)
    lib = ctypes.CDLL(str(out))
    vec = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
    for name, n_in in (("atan2", 2), ("sin", 1), ("cos", 1), ("hypot", 2), ("log", 1),
                       ("exp", 1)):
        fn = getattr(lib, f"quad_math_{name}_n")
        fn.argtypes = [*[vec] * (n_in + 1), ctypes.c_long]
        fn.restype = None
    lib.quad_math_atan2_try_n.argtypes = [vec] * 4 + [ctypes.c_long]
    lib.quad_math_atan2_try_n.restype = None
    return lib


@pytest.fixture(scope="module")
def qm(tmp_path_factory):
    return calls_of(build_library(tmp_path_factory.mktemp("quad_math") / "libquadmath_test.so"))


@pytest.fixture(scope="module")
def qm_fused(tmp_path_factory):
    """quad_math.h as the batch library's x86-64-v3 lane loops compile it: with FMA, which
    qm_atan2_try's exact products use (qm_two_prod_fused)."""
    if platform.machine().lower() not in ("x86_64", "amd64") or "fma" not in _cpu_flags():
        pytest.skip("this CPU has no x86 FMA")
    return calls_of(build_library(tmp_path_factory.mktemp("quad_math_fma") / "libqm_fma.so",
                                  ("-mavx2", "-mfma")))


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    return {flag for line in text.splitlines() if line.startswith("flags")
            for flag in line.split(":", 1)[1].split()}


def calls_of(lib: ctypes.CDLL):
    """qm(name, *args): quad_math.h's function `name` over arrays, through the library."""

    def call(name: str, *args) -> np.ndarray:
        args = [np.ascontiguousarray(a, dtype=np.float64) for a in args]
        out = np.empty_like(args[0])
        if name == "atan2_try":  # (results, decided)
            decided = np.empty_like(args[0])
            lib.quad_math_atan2_try_n(*args, out, decided, len(out))
            return out, decided.astype(bool)
        getattr(lib, f"quad_math_{name}_n")(*args, out, len(out))
        return out

    return call


# ---- the reference ---------------------------------------------------------------------------

def exact(name: str, a: float, b: float | None = None):
    """The mathematical value at PREC bits, for finite arguments (mpmath has no -0: atan2
    of y = +-0 by C99's rule, x = -0 or x < 0 giving pi, its sign checked elsewhere)."""
    with mpmath.workprec(PREC):
        if name == "atan2":
            if a == 0:
                return math.copysign(1, a) * mpmath.pi if math.copysign(1, b) < 0 else mpmath.mpf(0)
            return mpmath.atan2(a, b)
        if name == "hypot":
            return mpmath.sqrt(mpmath.mpf(a) ** 2 + mpmath.mpf(b) ** 2)
        return getattr(mpmath, name)(a)


def ulp_error(got: float, value) -> float:
    """|got - value| in units of the last place of value's binade (2^-1074 at least)."""
    with mpmath.workprec(PREC):
        magnitude = abs(value)
        if magnitude == 0:
            return 0.0 if got == 0 else INF
        exponent = int(mpmath.floor(mpmath.log(magnitude, 2)))
        # log2 at PREC bits cannot misplace a binade boundary by more than one: settle it.
        while mpmath.mpf(2) ** exponent > magnitude:
            exponent -= 1
        while mpmath.mpf(2) ** (exponent + 1) <= magnitude:
            exponent += 1
        exponent = max(exponent, -1022)  # subnormal: the ulp is 2^-1074
        return float(abs(mpmath.mpf(got) - value) / mpmath.mpf(2) ** (exponent - 52))


def correctly_rounded(got: float, value) -> bool:
    """got is the double nearest value (neither neighbour is nearer)."""
    with mpmath.workprec(PREC):
        distance = abs(mpmath.mpf(got) - value)
        return all(distance <= abs(mpmath.mpf(math.nextafter(got, toward)) - value)
                   for toward in (-INF, INF))


def accuracy(name: str, got: np.ndarray, *args: np.ndarray) -> tuple[float, int]:
    """Largest error in ulp and the number of results not correctly rounded."""
    worst, wrong = 0.0, 0
    for i, g in enumerate(got):
        value = exact(name, *(float(a[i]) for a in args))
        worst = max(worst, ulp_error(float(g), value))
        wrong += not correctly_rounded(float(g), value)
    return worst, wrong


# ---- the argument sets -----------------------------------------------------------------------

def table_points(rng, n: int, count: int) -> np.ndarray:
    """The points i/128 (i < count) and the doubles up to 8 steps beside them."""
    q = rng.integers(0, count, n) / 128.0
    steps = rng.integers(-8, 9, n)
    for i in range(8):
        q = np.where(np.abs(steps) > i, np.nextafter(q, np.where(steps < 0, -np.inf, np.inf)), q)
    return q


def exact_ratios(rng, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y, x) with |y/x| = q exactly (q <= 1, x a power of 2), any signs."""
    q, n = np.minimum(np.abs(q), 1.0), len(q)
    scale = 2.0 ** rng.integers(-60, 60, n)
    return q * scale * rng.choice([-1.0, 1.0], n), scale * rng.choice([-1.0, 1.0], n)


def atan2_sets(n: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(20261215)
    sign = lambda: rng.choice([-1.0, 1.0], n)  # noqa: E731
    tiny = 2.0 ** rng.uniform(-1074, 0, n)
    near = rng.uniform(0.5, 2.0, n)
    ratio = rng.integers(0, 129, n) / 128.0 * (1 + 2.0 ** -rng.uniform(20, 60, n) * sign())
    x = rng.uniform(0.1, 1.0, n)
    return {
        # The rotation matrix's entries, as the Euler angles take them.
        "entries of R": (rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)),
        "any magnitudes": (2.0 ** rng.uniform(-1090, 1020, n) * sign(),
                           2.0 ** rng.uniform(-1090, 1020, n) * sign()),
        "near +-pi": (tiny * sign(), -near),
        "near +-pi/2": (near * sign(), tiny * sign()),
        "near 0": (tiny * sign(), near),
        "near the diagonals": (x * sign(),
                               x * (1 + 2.0 ** -rng.uniform(1, 60, n) * sign()) * sign()),
        # Ratios at and beside the table's points k/64 and the midpoints between them.
        "beside the table's points": (x * np.minimum(ratio, 1.0) * sign(), x * sign()),
        # Exact ratios a few ulps from those points, where the rounding of 64 q + 0.5 once
        # chose the wrong one (1.3 ulp).
        "exact ratios at the table's points": exact_ratios(rng, table_points(rng, n, 129)),
    }


def sincos_sets(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20261216)
    k = rng.integers(-64, 65, n)
    multiples = np.array([float(mpmath.mpf(int(v)) * mpmath.pi / 2) for v in k])
    return {
        # Euler angles, their halves (quaternions) and the controller's yaw.
        "angles in (-2 pi, 2 pi)": rng.uniform(-2 * math.pi, 2 * math.pi, n),
        "any magnitudes to 2^26": 2.0 ** rng.uniform(-40, 26, n) * rng.choice([-1, 1], n),
        # The doubles nearest k pi/2 and a few ulps beside them: the reduction's hard cases.
        "near multiples of pi/2": multiples + rng.integers(-4, 5, n) * np.spacing(multiples),
        # The table's points j/64 and the midpoints between them, where j changes.
        "beside the table's points": (rng.integers(0, 102, n) / 128.0
                                      + rng.uniform(-2.0 ** -20, 2.0 ** -20, n)),
        "a few ulps from the table's points": table_points(rng, n, 102),
    }


def hypot_sets(n: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(20261217)
    return {
        "controller forces": (rng.uniform(-50, 50, n), rng.uniform(-50, 50, n)),
        "any magnitudes": (2.0 ** rng.uniform(-1020, 1020, n), 2.0 ** rng.uniform(-1020, 1020, n)),
        "near one axis": (rng.uniform(0.5, 2, n),
                          rng.uniform(0.5, 2, n) * 2.0 ** -rng.uniform(20, 70, n)),
    }


# The bound the analysis gives: an error of ~2^-66 of the result before the final rounding,
# i.e. 0.5 ulp + 2^-13 ulp. Measured (python tests/core/test_quad_math.py 100000): at most
# 0.499998 ulp, every one of the 2 million results correctly rounded.
MAX_ULP = 0.5001
N = 6000


@pytest.mark.parametrize("name", list(atan2_sets(1)))
def test_atan2_is_correctly_rounded_but_in_rare_cases(qm, name):
    y, x = atan2_sets(N)[name]
    worst, wrong = accuracy("atan2", qm("atan2", y, x), y, x)
    assert worst < MAX_ULP and wrong <= N // 10000, (name, worst, wrong)


def rotation_entries(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The Euler angles' atan2 arguments as a flight gives them: entries of rotation matrices
    of random attitudes near hover and far from it, exact zeros (a level start) among them."""
    rng = np.random.default_rng(20261224)
    q = rng.normal(size=(n, 4)) * np.where(rng.random((n, 1)) < 0.5, [1, 1e-3, 1e-3, 1e-3], 1)
    q[rng.random(n) < 0.05, 1:3] = 0.0
    q /= np.linalg.norm(q, axis=1)[:, None]
    w, x, y, z = q.T
    r31, r32, r33 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    r11, r21 = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    return (np.concatenate([-r31, r32, r21]),
            np.concatenate([np.sqrt(r11 * r11 + r21 * r21), r33, r11]))


@pytest.mark.parametrize("product", ["Dekker", "fused"])
@pytest.mark.parametrize("name", [*atan2_sets(1), "rotation entries", "C99 special cases"])
def test_the_fast_atan2_gives_qm_atan2s_bits_or_declines(request, qm, name, product):
    """qm_atan2_try (the Euler angles' fast path) returns qm_atan2's bits, signed zeros
    included, wherever its rounding test decides, and declines (for qm_atan2 to decide) only
    rarely: on the rotation entries a flight gives, fewer than 5 in 100 (the test's interval
    is 2^-62 of the result wide, 2^-9.5 of an ulp at worst: some 1 in 400 expected)."""
    if name == "rotation entries":
        y, x = rotation_entries(100_000)
    elif name == "C99 special cases":
        y, x = (np.array([a[i] for a, _ in ATAN2_SPECIAL] + [NAN, 1.0]) for i in (0, 1))
    else:
        y, x = atan2_sets(20_000)[name]
    # The fast path with the FMUs' products, and with the fused ones of the x86-64-v3 lanes;
    # the exact routine is the FMUs' in both.
    fast_qm = qm if product == "Dekker" else request.getfixturevalue("qm_fused")
    fast, decided = fast_qm("atan2_try", y, x)
    exact_bits = qm("atan2", y, x).view(np.int64)
    assert np.array_equal(fast.view(np.int64)[decided], exact_bits[decided]), name
    if name == "rotation entries":
        assert np.count_nonzero(~decided) < 0.05 * len(y)
        assert np.count_nonzero(~decided) > 0  # the fallback is exercised too
    if name == "C99 special cases":  # infinities, NaN, both zero: always the exact routine
        assert not decided[~np.isfinite(y) | ~np.isfinite(x) | ((y == 0) & (x == 0))].any()


@pytest.mark.parametrize("name", list(sincos_sets(1)))
@pytest.mark.parametrize("function", ["sin", "cos"])
def test_sin_and_cos_are_correctly_rounded_but_in_rare_cases(qm, function, name):
    x = sincos_sets(N)[name]
    worst, wrong = accuracy(function, qm(function, x), x)
    assert worst < MAX_ULP and wrong <= N // 10000, (name, worst, wrong)


@pytest.mark.parametrize("name", list(hypot_sets(1)))
def test_hypot_is_correctly_rounded_but_in_rare_cases(qm, name):
    x, y = hypot_sets(N)[name]
    worst, wrong = accuracy("hypot", qm("hypot", x, y), x, y)
    assert worst < MAX_ULP and wrong <= N // 10000, (name, worst, wrong)


def log_exp_sets(n: int) -> dict[str, tuple[str, np.ndarray]]:
    rng = np.random.default_rng(20261224)
    return {
        # The polar method's s in (0, 1), and any magnitudes, subnormals included.
        "log of (0, 1)": ("log", rng.uniform(0, 1, n)),
        "log near 1": ("log", 1 + rng.uniform(-2.0 ** -10, 2.0 ** -10, n)),
        "log of any magnitudes": ("log", 2.0 ** rng.uniform(-1074, 1023, n)),
        # The Gauss-Markov coefficients exp(-1/(rate tau)) and the ISA's powers.
        "exp near 0": ("exp", rng.uniform(-1e-3, 0, n)),
        "exp of its range": ("exp", rng.uniform(-708, 709, n)),
    }


@pytest.mark.parametrize("name", list(log_exp_sets(1)))
def test_log_and_exp_are_within_about_an_ulp(qm, name):
    """qm_log and qm_exp are not the table-driven double-double kind: faithful, not correctly
    rounded. Measured (N = 6000 per set): at most 1.04 ulp (exp near its overflow)."""
    function, x = log_exp_sets(N)[name]
    worst, _ = accuracy(function, qm(function, x), x)
    # 1.5 ulp: the polynomial's roundings on top of the last one; the sensors' noise needs
    # the same bits everywhere, not the last bit right. A wrong coefficient costs millions.
    assert worst < 1.5, (name, worst)


def test_log_and_exp_of_zeros_infinities_and_nan(qm):
    log = qm("log", [0.0, -0.0, INF, -1.0, NAN, 1.0])
    assert list(log[:3]) == [-INF, -INF, INF] and np.isnan(log[3:5]).all() and log[5] == 0.0
    exp = qm("exp", [0.0, 1000.0, -1000.0, INF, -INF, NAN])
    assert list(exp[:5]) == [1.0, INF, 0.0, INF, 0.0] and np.isnan(exp[5])


# C99 Annex F.9.1.4, and the angles of the axes and diagonals, correctly rounded.
def nearest(fraction_of_pi: float) -> float:
    with mpmath.workprec(PREC):
        return float(mpmath.pi * fraction_of_pi)


PI, PI_2, PI_4, PI_3_4 = (nearest(f) for f in (1, 0.5, 0.25, 0.75))
ATAN2_SPECIAL = [
    ((0.0, 1.0), 0.0), ((-0.0, 1.0), -0.0), ((0.0, 0.0), 0.0), ((-0.0, 0.0), -0.0),
    ((0.0, -0.0), PI), ((-0.0, -0.0), -PI), ((0.0, -1.0), PI), ((-0.0, -1.0), -PI),
    ((1.0, 0.0), PI_2), ((1.0, -0.0), PI_2), ((-1.0, 0.0), -PI_2), ((-1.0, -0.0), -PI_2),
    ((1.0, INF), 0.0), ((-1.0, INF), -0.0), ((1.0, -INF), PI), ((-1.0, -INF), -PI),
    ((INF, 1.0), PI_2), ((-INF, -1.0), -PI_2), ((INF, INF), PI_4), ((-INF, INF), -PI_4),
    ((INF, -INF), PI_3_4), ((-INF, -INF), -PI_3_4), ((1.0, 1.0), PI_4),
    ((-1.0, -1.0), -PI_3_4), ((5e-324, 1.0), 5e-324), ((5e-324, 5e-324), PI_4),
    ((1.0, 5e-324), PI_2), ((5e-324, -1.0), PI), ((1e308, 1e-308), PI_2),
    ((1e-308, 1e308), 0.0), ((-1e-300, 1e300), -0.0), ((1.7976931348623157e308,) * 2, PI_4),
]


@pytest.mark.parametrize(("args", "expected"), ATAN2_SPECIAL)
def test_atan2_of_zeros_infinities_and_extremes_is_c99s(qm, args, expected):
    got = qm("atan2", [args[0]], [args[1]])[0]
    assert got == expected and math.copysign(1, got) == math.copysign(1, expected), args


@pytest.mark.parametrize("args", [(NAN, 1.0), (1.0, NAN), (NAN, NAN), (NAN, INF), (INF, NAN)])
def test_atan2_of_nan_is_nan(qm, args):
    assert math.isnan(qm("atan2", [args[0]], [args[1]])[0])


def test_sin_cos_and_hypot_of_zeros_infinities_and_nan(qm):
    sin, cos = (lambda x, f=f: qm(f, [x])[0] for f in ("sin", "cos"))
    hypot = lambda x, y: qm("hypot", [x], [y])[0]  # noqa: E731
    assert math.copysign(1, sin(-0.0)) == -1 and sin(0.0) == 0 and cos(-0.0) == 1
    assert sin(5e-324) == 5e-324 and cos(5e-324) == 1.0 and sin(-2.0 ** -28) == -2.0 ** -28
    assert all(math.isnan(f(v)) for f in (sin, cos) for v in (INF, -INF, NAN))
    assert hypot(INF, NAN) == INF and hypot(NAN, -INF) == INF and math.isnan(hypot(NAN, 1.0))
    assert hypot(-3.0, 4.0) == 5.0 and hypot(0.0, -0.0) == 0.0 and hypot(5e-324, 0) == 5e-324
    assert hypot(1.7976931348623157e308, 1.7976931348623157e308) == INF  # overflows at the end
    tiny, big = 2.0 ** -1074, 2.0 ** 900
    assert hypot(3 * tiny, 4 * tiny) == 5 * tiny and hypot(3 * big, -4 * big) == 5 * big
    # Beyond 2^26 the reduction is exact modulo the double nearest 2 pi, not 2 pi: still a
    # sine (and the same bits everywhere, checked under wine), no longer accurate.
    assert all(-1 <= f(v) <= 1 for f in (sin, cos) for v in (2.0 ** 26, -1e22, 1.79e308))


def test_the_headers_constants_are_mpmaths():
    """Every hex constant of quad_math.h's tables, against tests/support/quad_math_tables.py."""
    text = HEADER.read_text()
    tables = quad_math_tables.constants()

    def numbers(block_start: str) -> list[float]:
        block = text[text.index(block_start):]
        block = block[block.index("{") + 1:block.index("};")]
        return [float.fromhex(v) for v in re.findall(r"-?0x[0-9a-f.]+p[-+]\d+", block)]

    assert numbers("QM_ATAN[65][2]") == [v for row in tables["atan"] for v in row]
    assert numbers("QM_SINCOS[52][4]") == [v for row in tables["sincos"] for v in row]
    for name, key in (("QM_PI =", "pi"), ("QM_PI_2 =", "pi_2")):
        assert numbers(name) == list(tables[key]), name
    defines = dict(re.findall(r"#define (QM_\w+) (-?0x[0-9a-f.]+p[-+]\d+)", text))
    assert [float.fromhex(defines[f"QM_PIO2_{i}"]) for i in range(1, 5)] == tables["pi_2_parts"]
    assert float.fromhex(defines["QM_2_PI"]) == tables["2_pi"]
    assert float.fromhex(defines["QM_2PI"]) == tables["2pi"]
    with mpmath.workprec(PREC):  # the parts sum to pi/2 to 2^-130
        assert abs(sum(mpmath.mpf(v) for v in tables["pi_2_parts"]) - mpmath.pi / 2) < 2.0 ** -130


def test_quad_math_gives_the_same_bits_under_wine_as_on_linux(tmp_path):
    """The header built by zig for Windows and run under wine, against gcc's Linux build, on
    the arguments of the accuracy tests and 10^5 more: every result bit for bit."""
    wine = wine_command()
    require(wine is not None, "wine", "apt-get install wine64")
    rng = np.random.default_rng(7)
    a = [np.concatenate([*(p[0] for p in atan2_sets(N).values()),
                         *sincos_sets(N).values(), *(p[0] for p in hypot_sets(N).values())])]
    b = [np.concatenate([*(p[1] for p in atan2_sets(N).values()),
                         *(rng.uniform(-1, 1, N) for _ in sincos_sets(1)),
                         *(p[1] for p in hypot_sets(N).values())])]
    a.append(rng.uniform(-4 * math.pi, 4 * math.pi, 100_000))
    b.append(rng.uniform(-1, 1, 100_000))
    a.append(np.array([2.0 ** 26, -1e22, 1.79e308, 0.0, -0.0, INF, NAN, 5e-324]))
    b.append(np.array([-0.0, 0.0, 1.0, -0.0, -1.0, INF, 1.0, -5e-324]))
    pairs = np.stack([np.concatenate(a), np.concatenate(b)], axis=1)
    pairs.astype("<f8").tofile(tmp_path / "in.bin")
    exe = tmp_path / "quad_math_bits.exe"
    windows_executable([*CFLAGS, BITS_SOURCE], exe)
    subprocess.run([shutil.which("cc") or "gcc", *CFLAGS, str(BITS_SOURCE), "-o",
                    str(tmp_path / "quad_math_bits"), "-lm"],
                   check=True, capture_output=True, text=True)
    out = run([*wine, str(exe), str(tmp_path / "in.bin"), str(tmp_path / "win.bin")],
              env=wine_env())
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    out = run([str(tmp_path / "quad_math_bits"), str(tmp_path / "in.bin"),
               str(tmp_path / "linux.bin")])
    assert out.returncode == 0, out.stderr[-2000:]
    on_windows, on_linux = ((tmp_path / f).read_bytes() for f in ("win.bin", "linux.bin"))
    assert len(on_linux) == 6 * 8 * len(pairs)
    assert on_windows == on_linux


LIBM_BITS_SOURCE = ROOT / "tests" / "c" / "libm_bits.c"
LIBM_NAMES = ("sin(angle/2)", "cos(angle/2)", "sin(angle)", "cos(angle)", "atan2(R entries)",
              "hypot(forces)", "exp", "log", "sqrt")


def libm_differences(n: int) -> None:
    """How often glibc's and wine's UCRT's own functions differ (tests/c/libm_bits.c)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        flags = ["-std=c99", "-O2", "-ffp-contract=off", str(LIBM_BITS_SOURCE)]
        windows_executable(flags, tmp / "libm_bits.exe")
        subprocess.run(["cc", *flags, "-o", str(tmp / "libm_bits"), "-lm"], check=True)
        subprocess.run([*wine_command(), str(tmp / "libm_bits.exe"), str(n), str(tmp / "w")],
                       check=True, env=wine_env())
        subprocess.run([str(tmp / "libm_bits"), str(n), str(tmp / "l")], check=True)
        on_windows, on_linux = (np.fromfile(tmp / f, "<i8").reshape(n, -1) for f in "wl")
    print(f"{'function':18s} {'differ':>8s} of {n}   max ulps apart")
    for j, name in enumerate(LIBM_NAMES):
        apart = np.abs(on_windows[:, j] - on_linux[:, j])  # same sign: bit patterns order
        print(f"{name:18s} {np.count_nonzero(apart):8d} ({np.count_nonzero(apart) / n:6.2%})"
              f"   {apart.max()}")


def main() -> None:
    """The accuracy table: per set, the largest error in ulp and the share correctly rounded."""
    import tempfile

    if sys.argv[1:2] == ["--libm"]:
        libm_differences(int(sys.argv[2]) if len(sys.argv) > 2 else 1_000_000)
        return
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
    with tempfile.TemporaryDirectory() as tmp:
        lib = build_library(Path(tmp) / "libquadmath_test.so")

        def call(name, *args):
            args = [np.ascontiguousarray(v, dtype=np.float64) for v in args]
            out = np.empty_like(args[0])
            getattr(lib, f"quad_math_{name}_n")(*args, out, len(out))
            return out

        rows = [("atan2", k, v) for k, v in atan2_sets(n).items()]
        rows += [(f, k, (v,)) for f in ("sin", "cos") for k, v in sincos_sets(n).items()]
        rows += [("hypot", k, v) for k, v in hypot_sets(n).items()]
        print(f"{'function':8s} {'arguments':36s} {'n':>7s} {'max ulp':>9s}"
              f" {'correctly rounded':>18s}")
        for function, name, args in rows:
            worst, wrong = accuracy(function, call(function, *args), *args)
            print(f"{function:8s} {name:36s} {n:7d} {worst:9.6f} {1 - wrong / n:18.6%}")


if __name__ == "__main__":
    main()
